//! Real separate hosts: one actor per Linux network namespace, joined by veth pairs to a
//! bridge in a hub namespace, a full instruction run end to end over the veths — once as
//! a peer mesh, once through a router in its own namespace. Needs root (`ip netns`);
//! every namespace is deleted when the test ends, failed or not.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use sayzen_tests::{sayzen_bin, temp_dir, Procs};

/// Namespaces made for one test: a hub with a bridge, and hosts `10.77.0.(i+1)/24`.
struct Hosts {
    hub: String,
    hosts: Vec<String>,
    children: Procs,
}

fn ip(args: &[&str]) {
    let out = Command::new("ip").args(args).output().expect("run ip");
    assert!(
        out.status.success(),
        "ip {}: {} (the namespace tests need root and iproute2)",
        args.join(" "),
        String::from_utf8_lossy(&out.stderr)
    );
}

impl Hosts {
    fn new(tag: &str, n: usize) -> Hosts {
        let base = format!("sz{}{tag}", std::process::id() % 100_000);
        let mut h = Hosts {
            hub: format!("{base}hub"),
            hosts: Vec::new(),
            children: Procs::default(),
        };
        // A failure part-way still deletes what was made (Drop).
        ip(&["netns", "add", &h.hub]);
        ip(&["-n", &h.hub, "link", "add", "br0", "type", "bridge"]);
        ip(&["-n", &h.hub, "link", "set", "br0", "up"]);
        for i in 0..n {
            let ns = format!("{base}{i}");
            ip(&["netns", "add", &ns]);
            h.hosts.push(ns.clone());
            let port = format!("p{i}");
            ip(&[
                "link", "add", "eth0", "netns", &ns, "type", "veth", "peer", "name", &port,
                "netns", &h.hub,
            ]);
            ip(&["-n", &h.hub, "link", "set", &port, "master", "br0"]);
            ip(&["-n", &h.hub, "link", "set", &port, "up"]);
            ip(&[
                "-n",
                &ns,
                "addr",
                "add",
                &format!("10.77.0.{}/24", i + 1),
                "dev",
                "eth0",
            ]);
            ip(&["-n", &ns, "link", "set", "eth0", "up"]);
            ip(&["-n", &ns, "link", "set", "lo", "up"]);
        }
        h
    }

    fn addr(i: usize) -> String {
        format!("10.77.0.{}", i + 1)
    }

    fn command(&self, host: usize, args: &[&str]) -> Command {
        let mut c = Command::new("ip");
        c.args(["netns", "exec", &self.hosts[host]])
            .arg(sayzen_bin())
            .args(args);
        c
    }

    /// Starts a long-running actor on `host`, its log in `log`.
    fn spawn(&mut self, host: usize, args: &[&str], log: &Path) {
        let f = std::fs::File::create(log).unwrap();
        let child = self
            .command(host, args)
            .stdout(Stdio::null())
            .stderr(f)
            .spawn()
            .expect("start an actor in its namespace");
        self.children.adopt(&format!("host{host}"), child);
    }

    fn run(&self, host: usize, args: &[&str]) -> Output {
        self.command(host, args).output().expect("run in namespace")
    }

    /// Stops the actors gently (Ctrl-C), so that the recorder finishes its file.
    fn stop(&mut self) {
        for p in &self.children.0 {
            sayzen_tests::interrupt(p.child.id());
        }
        let t = Instant::now();
        for p in &mut self.children.0 {
            let c = &mut p.child;
            while t.elapsed() < Duration::from_secs(10) {
                if let Ok(Some(_)) = c.try_wait() {
                    break;
                }
                std::thread::sleep(Duration::from_millis(100));
            }
        }
    }
}

impl Drop for Hosts {
    fn drop(&mut self) {
        // The processes first (dropping the guard kills them), then their namespaces.
        drop(std::mem::take(&mut self.children));
        for ns in self.hosts.iter().chain([&self.hub]) {
            let _ = Command::new("ip").args(["netns", "del", ns]).status();
        }
    }
}

fn logs(dir: &Path) -> String {
    let mut out = String::new();
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        if e.path().extension().is_some_and(|x| x == "log") {
            let text = std::fs::read_to_string(e.path()).unwrap_or_default();
            let tail: Vec<&str> = text.lines().rev().take(15).collect();
            out.push_str(&format!("--- {}\n", e.path().display()));
            for l in tail.into_iter().rev() {
                out.push_str(l);
                out.push('\n');
            }
        }
    }
    out
}

/// One instruction from a client on the last host, until it ends; the recording's
/// channels afterwards.
fn instruct_and_check(h: &mut Hosts, dir: &Path, client_args: &[&str], recording: &PathBuf) {
    let mut args = vec![
        "instruct",
        "put the blue block in the green bowl",
        "--success",
        "in(blue block, green bowl)",
        "--wait",
        "--json",
    ];
    args.extend_from_slice(client_args);
    // The actors find each other within seconds; a first instruction before the
    // planner is up finds no queryable, so try for a while (bounded).
    let t = Instant::now();
    let out = loop {
        let out = h.run(h.hosts.len() - 1, &args);
        if out.status.code() != Some(3) || t.elapsed() > Duration::from_secs(60) {
            break out;
        }
        std::thread::sleep(Duration::from_secs(1));
    };
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        out.status.success(),
        "instruct: {:?}\n{stdout}\n{}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr),
        logs(dir)
    );
    let plan: serde_json::Value = serde_json::from_str(stdout.trim()).expect("plan JSON");
    assert_eq!(plan["state"]["state"], "succeeded", "{plan}");
    h.stop();
    let ins = Command::new(sayzen_bin())
        .args(["inspect", "--json"])
        .arg(recording)
        .output()
        .unwrap();
    let v: serde_json::Value = serde_json::from_slice(&ins.stdout).expect("inspect JSON");
    assert_eq!(v["truncated"], false, "{v}");
    let topics = v["channels"].to_string();
    for t in ["sim/obs", "sim/cmd", "planner/events", "skills/pick/result"] {
        assert!(
            topics.contains(t),
            "{t} not recorded across hosts: {topics}"
        );
    }
}

#[test]
fn an_instruction_runs_across_namespaces_as_a_peer_mesh() {
    let dir = temp_dir("netns-peers");
    // Hosts: 0 sim, 1 skills, 2 planner, 3 recorder, 4 the user's client.
    let mut h = Hosts::new("p", 5);
    let me = |i: usize| format!("tcp/{}:7447", Hosts::addr(i));
    let sim = me(0);
    h.spawn(
        0,
        &["sim", "--speed", "2", "-l", &sim],
        &dir.join("sim.log"),
    );
    h.spawn(
        1,
        &["skills", "--experts", "-l", &me(1), "-e", &sim],
        &dir.join("skills.log"),
    );
    h.spawn(
        2,
        &["planner", "-l", &me(2), "-e", &sim],
        &dir.join("planner.log"),
    );
    let rec = dir.join("peers.mcap");
    let rec_s = rec.to_string_lossy().to_string();
    h.spawn(
        3,
        &["recorder", "--out", &rec_s, "-l", &me(3), "-e", &sim],
        &dir.join("recorder.log"),
    );
    let planner = me(2);
    instruct_and_check(&mut h, &dir, &["-e", &planner], &rec);
}

#[test]
fn an_instruction_runs_across_namespaces_through_a_router() {
    let dir = temp_dir("netns-router");
    // Hosts: 0 router, 1 sim, 2 skills, 3 planner, 4 recorder, 5 the user's client; every
    // actor is a zenoh client of the router, so all traffic goes through it.
    let mut h = Hosts::new("r", 6);
    let router = format!("tcp/{}:7447", Hosts::addr(0));
    // zenohd from crates.io when CI has installed it (SAYZEN_ZENOHD), else sayzen's own
    // router-mode session; both are zenoh 1.10 routers.
    match std::env::var_os("SAYZEN_ZENOHD") {
        Some(zenohd) => {
            eprintln!("router: {}", zenohd.to_string_lossy());
            let f = std::fs::File::create(dir.join("router.log")).unwrap();
            let child = Command::new("ip")
                .args(["netns", "exec", &h.hosts[0]])
                .arg(zenohd)
                .args(["-l", &router, "--no-multicast-scouting"])
                .stdout(Stdio::null())
                .stderr(f)
                .spawn()
                .expect("start zenohd in its namespace");
            h.children.adopt("router", child);
        }
        None => {
            eprintln!("router: sayzen router (set SAYZEN_ZENOHD to use zenohd)");
            h.spawn(0, &["router", "-l", &router], &dir.join("router.log"));
        }
    }
    std::thread::sleep(Duration::from_millis(500));
    let c = ["-m", "client", "-e", router.as_str()];
    let with = |a: &[&str]| {
        [a, &c[..]]
            .concat()
            .iter()
            .map(|s| s.to_string())
            .collect::<Vec<_>>()
    };
    let sim = with(&["sim", "--speed", "2"]);
    h.spawn(
        1,
        &sim.iter().map(|s| s.as_str()).collect::<Vec<_>>(),
        &dir.join("sim.log"),
    );
    let skills = with(&["skills", "--experts"]);
    h.spawn(
        2,
        &skills.iter().map(|s| s.as_str()).collect::<Vec<_>>(),
        &dir.join("skills.log"),
    );
    let planner = with(&["planner"]);
    h.spawn(
        3,
        &planner.iter().map(|s| s.as_str()).collect::<Vec<_>>(),
        &dir.join("planner.log"),
    );
    let rec = dir.join("router.mcap");
    let rec_s = rec.to_string_lossy().to_string();
    let recorder = with(&["recorder", "--out", &rec_s]);
    h.spawn(
        4,
        &recorder.iter().map(|s| s.as_str()).collect::<Vec<_>>(),
        &dir.join("recorder.log"),
    );
    instruct_and_check(&mut h, &dir, &c, &rec);
}
