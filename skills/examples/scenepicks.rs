//! Every block of each scene of a suite picked by the learned policy in lockstep
//! (no bus, no wall clock), with the value network's estimate before it ran; up to
//! TRIES tries, each after a back-off (`rollout::drive_with_retries`, what the skill
//! actor and the planner's retries do):
//! `cargo run --release -p sayzen-skills --example scenepicks -- SUITE.jsonl [MODELS [TRIES]]`.
use sayzen_schemas::{Header, SceneSpec};
use sayzen_sim::experts::Task;
use sayzen_sim::{SimConfig, World};
use sayzen_skills::encoder::Encoder;
use sayzen_skills::runner::SkillPolicy;
use sayzen_skills::value::ValueNet;

fn main() -> anyhow::Result<()> {
    let suite = std::env::args().nth(1).expect("suite");
    let dir = std::path::PathBuf::from(std::env::args().nth(2).unwrap_or("models".into()));
    let enc = Encoder::from_cache()?;
    let pol = SkillPolicy::load(&dir.join("pick-film.safetensors"))?;
    let val = ValueNet::load(&dir.join("pick-film-value.safetensors"))?;
    let retries: u32 = std::env::args()
        .nth(3)
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    let (mut ok, mut all) = (0, 0);
    for line in std::fs::read_to_string(&suite)?.lines() {
        let v: serde_json::Value = serde_json::from_str(line)?;
        let scene: SceneSpec = serde_json::from_value(v["scene"].clone())?;
        let id = v["id"].as_str().unwrap_or("?");
        for obj in scene.objects.iter().filter(|o| o.ends_with("block")) {
            let text = format!("pick up the {obj}");
            let task = Task::parse(&text).expect("task");
            let cond = pol.condition(&task, &text, |t: &str| Ok(enc.embed(t)?))?;
            let mut world = World::new(SimConfig::default(), &scene)?;
            let obs = world.observe(Header::new("probe"));
            let vcond = sayzen_skills::runner::condition(val.config(), &task, &text, |t: &str| {
                Ok(enc.embed(t)?)
            })?;
            let value = val.values_for(&obs, &[vcond])?[0];
            let st0 = world.state(Header::new("probe"));
            let target = obj.clone();
            let tries = sayzen_skills::rollout::drive_with_retries(
                &pol,
                &mut world,
                &cond,
                60,
                retries,
                &|w: &World| w.held() == Some(target.as_str()),
            )?;
            let held = world.held() == Some(obj.as_str());
            all += 1;
            ok += held as u32;
            let st = world.state(Header::new("probe"));
            let pos = |n: &str| {
                st0.objects
                    .iter()
                    .find(|o| o.name == n)
                    .map(|o| (o.pose.position[0], o.pose.position[1]))
                    .unwrap_or_default()
            };
            let start = pos(obj);
            let others: Vec<String> = st0
                .objects
                .iter()
                .filter(|o| &o.name != obj)
                .map(|o| {
                    format!(
                        "{} ({:.2},{:.2})",
                        o.name, o.pose.position[0], o.pose.position[1]
                    )
                })
                .collect();
            let ee = &st.ee_pose.position;
            println!("{id:22} {obj:14} value {value:.2} held {held:5} tries {tries} at ({:.2},{:.2}) ee ({:.2},{:.2},{:.2}) | {}", start.0, start.1, ee[0], ee[1], ee[2], others.join(", "));
        }
    }
    println!("{ok}/{all}");
    Ok(())
}
