//! The learned affordance of a few texts in one scene, from the home pose.
//!
//! `cargo run --release -p sayzen-skills --example affordance -- models/pick-film-value.safetensors SEED OBJECT...`
use sayzen_schemas::{Header, SceneSpec};
use sayzen_sim::{SimConfig, World};
use sayzen_skills::data::Skill;
use sayzen_skills::encoder::Encoder;
use sayzen_skills::value::ValueNet;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let net = ValueNet::load(std::path::Path::new(&args[1])).unwrap();
    let seed: u64 = args[2].parse().unwrap();
    let scene = SceneSpec {
        objects: args[3..].to_vec(),
        seed,
        poses: None,
    };
    let world = World::new(SimConfig::default(), &scene).unwrap();
    let enc = Encoder::from_cache().unwrap();
    let texts: Vec<String> = scene
        .objects
        .iter()
        .map(|o| format!("pick up the {o}"))
        .chain(["pick up the purple block".to_string()])
        .collect();
    let obs = world.observe(Header::new("x"));
    let v = net.affordances(Skill::Pick, &enc, &texts, &obs).unwrap();
    for (t, v) in texts.iter().zip(v) {
        println!("{v:.3} {t}");
    }
    if let Ok(out) = std::env::var("PNG") {
        let fr = world.render().unwrap();
        let f = std::fs::File::create(out).unwrap();
        let mut en = png::Encoder::new(f, fr.width, fr.height);
        en.set_color(png::ColorType::Rgb);
        en.set_depth(png::BitDepth::Eight);
        en.write_header()
            .unwrap()
            .write_image_data(&fr.rgb)
            .unwrap();
    }
}
