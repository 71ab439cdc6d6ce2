//! The encoder against reference vectors from an independent numpy implementation
//! (`scripts/minilm_reference.py`; how they were made is written there and in the
//! JSON file). Needs the model: the test fetches it through the resolver on first use.

use sayzen_skills::encoder::{cosine, Encoder, EncoderError, DIM};
use sayzen_skills::models;

#[derive(serde::Deserialize)]
struct Reference {
    sentences: Vec<Sentence>,
}

#[derive(serde::Deserialize)]
struct Sentence {
    text: String,
    embedding: Vec<f32>,
}

fn encoder() -> Encoder {
    let dir = models::resolve(models::MINILM.name).expect("the MiniLM model");
    Encoder::load(&dir).expect("load the encoder")
}

#[test]
fn embeddings_match_the_independent_reference_to_1e3() {
    let text = include_str!("data/minilm_reference.json");
    let reference: Reference = serde_json::from_str(text).unwrap();
    assert!(reference.sentences.len() >= 5);
    let enc = encoder();
    for s in &reference.sentences {
        let v = enc.embed(&s.text).unwrap();
        assert_eq!(v.len(), DIM);
        assert_eq!(s.embedding.len(), DIM);
        let worst = v
            .iter()
            .zip(&s.embedding)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(worst < 1e-3, "{:?}: largest difference {worst}", s.text);
        let norm: f32 = v.iter().map(|x| x * x).sum::<f32>().sqrt();
        assert!((norm - 1.0).abs() < 1e-4, "norm {norm}");
    }
    // Cached: the same text gives the same vector without running the model again.
    let before = enc.cached();
    let again = enc.embed(&reference.sentences[0].text).unwrap();
    assert_eq!(enc.cached(), before);
    assert!((cosine(&again, &reference.sentences[0].embedding) - 1.0).abs() < 1e-4);
}

#[test]
fn empty_and_huge_texts_are_refused() {
    let enc = encoder();
    assert!(matches!(enc.embed(""), Err(EncoderError::Empty)));
    assert!(matches!(enc.embed("   \n"), Err(EncoderError::Empty)));
    let huge = "pick up the red block ".repeat(1000);
    assert!(matches!(enc.embed(&huge), Err(EncoderError::TooLong(_))));
    assert_eq!(enc.cached(), 0);
}

#[test]
fn the_object_words_follow_the_instruction_in_a_words_network() {
    use sayzen_sim::experts::Task;
    use sayzen_sim::predicates::Zone;
    use sayzen_skills::policy::{PolicyConfig, Variant};
    use sayzen_skills::runner::condition;
    let enc = encoder();
    let embed = |t: &str| Ok(enc.embed(t)?);
    let task = Task::Pick("purple block".into());
    let text = "grasp the purple cube";
    let plain = condition(&PolicyConfig::new(Variant::Film), &task, text, embed).unwrap();
    assert_eq!(plain, enc.embed(text).unwrap());
    let cfg = PolicyConfig::new(Variant::Film).with_words(true);
    assert_eq!(cfg.cond_dim, 3 * DIM);
    let c = condition(&cfg, &task, text, embed).unwrap();
    assert_eq!(c.len(), 3 * DIM);
    assert_eq!(c[..DIM], plain[..]);
    assert_eq!(c[DIM..2 * DIM], enc.embed("purple").unwrap()[..]);
    assert_eq!(c[2 * DIM..], enc.embed("block").unwrap()[..]);
    // A zone names no object: its words are zeros.
    let zone = Task::PlaceAt(Zone::Left);
    let z = condition(&cfg, &zone, "place it on the left side", embed).unwrap();
    assert_eq!(z.len(), 3 * DIM);
    assert!(z[DIM..].iter().all(|&v| v == 0.0));
}
