fn main() {
    let t = std::time::Instant::now();
    for r in sayzen_sim::experts::evaluate(200) {
        println!("{} {}/{} {:.3} ticks {:.1} {:?}", r.expert, r.successes, r.episodes, r.success_rate, r.mean_ticks, r.failures);
    }
    println!("{:?}", t.elapsed());
}
