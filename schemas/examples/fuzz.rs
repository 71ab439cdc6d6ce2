//! The decoders fuzzed: `cargo run --release -p sayzen-schemas --example fuzz -- [N] [SEED]`
//! (default a million mutated inputs per message type). Prints what each type's decoder
//! accepted; a panic would abort the run with its input's type.

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: u64 = args
        .get(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(1_000_000);
    let seed: u64 = args.get(2).and_then(|a| a.parse().ok()).unwrap_or(2026);
    let t = std::time::Instant::now();
    let counts = sayzen_schemas::fuzz::run(n, seed);
    let total: u64 = counts.iter().map(|c| c.inputs).sum();
    for c in &counts {
        println!(
            "{:<26} {:>9} inputs, {:>8} accepted by its decoder",
            c.name, c.inputs, c.accepted
        );
    }
    println!(
        "{total} inputs ({} types × {n}), each decoded as all {} types: no panic, {:.1} s",
        counts.len(),
        counts.len(),
        t.elapsed().as_secs_f64()
    );
}
