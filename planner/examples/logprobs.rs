//! The log-probability of every token of a text under a model, as JSON on stdout (what
//! `scripts/llama_logprobs.py` compares with llama.cpp's): one causal forward from the
//! start (after the model's BOS, where it wants one), so a text longer than a sliding
//! window (Gemma 3's 512 positions) tests the window.
//!
//! `cargo run --release -p sayzen-planner --example logprobs -- MODEL.gguf TEXT_FILE`
use sayzen_planner::llm::Llm;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let (Some(model), Some(text)) = (args.get(1), args.get(2)) else {
        return Err("usage: logprobs MODEL.gguf TEXT_FILE".into());
    };
    let mut llm = Llm::load(std::path::Path::new(model))?;
    let text = std::fs::read_to_string(text)?;
    let tokens = llm.tokenize_start(&text)?;
    let lps = llm.token_logprobs(&tokens)?;
    let doc = serde_json::json!({ "tokens": tokens, "logprobs": lps });
    println!("{doc}");
    Ok(())
}
