//! mTLS and access control: every actor reaches the bus through a router over TLS with a
//! client certificate (test certificates made here with rcgen); the router's access
//! control lets only the planner send skill goals and only skill actors publish
//! `sim/cmd`. An authorised user's instruction runs end to end; an intruder (a valid
//! certificate with an unknown name), an authenticated user trying to command the robot,
//! and a client without a certificate are all refused, and the robot does not move.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use rcgen::{BasicConstraints, CertificateParams, DnType, IsCa, Issuer, KeyPair};
use sayzen::bus;
use sayzen::net::{Role, ZenohArgs};
use sayzen_schemas::{
    encode, Action, ActorStatus, Header, Instruction, Keys, SkillGoal, WorldState,
};
use sayzen_tests::{free_port, sayzen_bin, temp_dir, Procs};

const NAMES: [&str; 7] = [
    "router", "sim", "skills", "planner", "recorder", "user", "intruder",
];

/// A CA and one certificate per name, as PEM files in `dir`.
fn certificates(dir: &Path) {
    let mut ca = CertificateParams::new(Vec::<String>::new()).unwrap();
    ca.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
    ca.distinguished_name
        .push(DnType::CommonName, "sayzen test CA");
    let ca_key = KeyPair::generate().unwrap();
    let ca_cert = ca.self_signed(&ca_key).unwrap();
    std::fs::write(dir.join("ca.pem"), ca_cert.pem()).unwrap();
    let issuer = Issuer::new(ca, ca_key);
    for name in NAMES {
        let mut p =
            CertificateParams::new(vec!["localhost".to_string(), "127.0.0.1".to_string()]).unwrap();
        p.distinguished_name.push(DnType::CommonName, name);
        let key = KeyPair::generate().unwrap();
        let cert = p.signed_by(&key, &issuer).unwrap();
        std::fs::write(dir.join(format!("{name}.pem")), cert.pem()).unwrap();
        std::fs::write(dir.join(format!("{name}-key.pem")), key.serialize_pem()).unwrap();
    }
}

fn router_config(dir: &Path, port: u16) -> String {
    let d = dir.display();
    format!(
        r#"{{
  mode: "router",
  listen: {{ endpoints: ["tls/127.0.0.1:{port}"] }},
  scouting: {{ multicast: {{ enabled: false }} }},
  transport: {{ link: {{ tls: {{
    root_ca_certificate: "{d}/ca.pem",
    listen_certificate: "{d}/router.pem",
    listen_private_key: "{d}/router-key.pem",
    enable_mtls: true,
  }} }} }},
  access_control: {{
    enabled: true,
    default_permission: "deny",
    rules: [
      {{ id: "bus", permission: "allow", flows: ["ingress", "egress"],
        messages: ["put", "delete", "declare_subscriber", "query", "reply", "declare_queryable",
                   "liveliness_token", "liveliness_query", "declare_liveliness_subscriber"],
        key_exprs: ["sayzen/**"] }},
      {{ id: "goals", permission: "deny", flows: ["ingress"], messages: ["query"],
        key_exprs: ["sayzen/*/skills/*/goal", "sayzen/*/skills/*/cancel"] }},
      {{ id: "commands", permission: "deny", flows: ["ingress"], messages: ["put"],
        key_exprs: ["sayzen/*/sim/cmd"] }},
    ],
    subjects: [
      {{ id: "planner", cert_common_names: ["planner"] }},
      {{ id: "skills", cert_common_names: ["skills"] }},
      {{ id: "others", cert_common_names: ["sim", "recorder", "user"] }},
    ],
    policies: [
      {{ rules: ["bus"], subjects: ["planner", "skills", "others"] }},
      {{ rules: ["goals"], subjects: ["skills", "others"] }},
      {{ rules: ["commands"], subjects: ["planner", "others"] }},
    ],
  }},
}}"#
    )
}

fn client_config(dir: &Path, port: u16, name: Option<&str>) -> String {
    let d = dir.display();
    let cert = match name {
        Some(n) => format!(
            r#"enable_mtls: true, connect_certificate: "{d}/{n}.pem", connect_private_key: "{d}/{n}-key.pem","#
        ),
        None => String::new(),
    };
    format!(
        r#"{{
  mode: "client",
  connect: {{ endpoints: ["tls/127.0.0.1:{port}"], timeout_ms: 3000, exit_on_failure: true }},
  scouting: {{ multicast: {{ enabled: false }} }},
  transport: {{ link: {{ tls: {{ root_ca_certificate: "{d}/ca.pem", {cert} }} }} }},
}}"#
    )
}

fn args_with(config: &Path) -> ZenohArgs {
    ZenohArgs {
        config: Some(config.to_path_buf()),
        robot: "bot".into(),
        ..Default::default()
    }
}

#[test]
fn only_the_planner_commands_skills_and_only_skills_command_the_robot() {
    let dir = temp_dir("security");
    certificates(&dir);
    let port = free_port();
    std::fs::write(dir.join("router.json5"), router_config(&dir, port)).unwrap();
    for n in NAMES.iter().skip(1) {
        std::fs::write(
            dir.join(format!("{n}.json5")),
            client_config(&dir, port, Some(n)),
        )
        .unwrap();
    }
    std::fs::write(dir.join("nocert.json5"), client_config(&dir, port, None)).unwrap();
    let spawn = |args: &[&str], name: &str| {
        Command::new(sayzen_bin())
            .args(args)
            .arg("-c")
            .arg(dir.join(format!("{name}.json5")))
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(dir.join(format!("{name}.log"))).unwrap())
            .spawn()
            .expect("start an actor")
    };
    // zenohd from crates.io when CI has installed it (SAYZEN_ZENOHD), else sayzen's own
    // router; both read the same configuration.
    let router = match std::env::var_os("SAYZEN_ZENOHD") {
        Some(zenohd) => Command::new(zenohd)
            .arg("-c")
            .arg(dir.join("router.json5"))
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(dir.join("router.log")).unwrap())
            .spawn()
            .expect("start zenohd"),
        None => spawn(&["router"], "router"),
    };
    let mut actors = Procs::one("router", router);
    std::thread::sleep(Duration::from_millis(800));
    actors.adopt("sim", spawn(&["sim", "--speed", "2"], "sim"));
    actors.adopt("skills", spawn(&["skills", "--experts"], "skills"));
    actors.adopt("planner", spawn(&["planner"], "planner"));

    let keys = Keys::new("bot").unwrap();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let user = args_with(&dir.join("user.json5"))
            .open(Role::Client)
            .await
            .expect("user connects");
        // The sim is up once the user can read its state.
        let t = Instant::now();
        let before: WorldState = loop {
            if let Ok(s) = bus::get(&user, &keys.sim_state(), Duration::from_secs(1)).await {
                break s;
            }
            assert!(
                t.elapsed() < Duration::from_secs(30),
                "no sim behind the router"
            );
        };

        // And the planner once it answers the user (its model takes a few seconds).
        while bus::get::<ActorStatus>(&user, &keys.actor_status("planner"), Duration::from_secs(1))
            .await
            .is_err()
        {
            assert!(
                t.elapsed() < Duration::from_secs(60),
                "no planner behind the router"
            );
        }

        // An intruder: a certificate from the same CA, a name the router does not know.
        let intruder = args_with(&dir.join("intruder.json5"))
            .open(Role::Client)
            .await
            .expect("TLS itself works");
        let ins = Instruction {
            header: Header::new("intruder"),
            text: "put the blue block in the green bowl".into(),
            success: vec![],
        };
        let r = bus::request::<_, sayzen_schemas::InstructReply>(
            &intruder,
            &keys.planner_instruct(),
            &ins,
            Duration::from_secs(3),
        )
        .await;
        assert!(r.is_err(), "the intruder was let instruct: {r:?}");
        let goal = SkillGoal {
            header: Header::new("intruder"),
            goal_id: "g-intruder".into(),
            plan_id: "p-intruder".into(),
            text: "pick up the blue block".into(),
            instance: None,
        };
        for (who, s) in [("intruder", &intruder), ("user", &user)] {
            let r = bus::request::<_, sayzen_schemas::GoalReply>(
                s,
                &keys.skill_goal("pick"),
                &goal,
                Duration::from_secs(3),
            )
            .await;
            assert!(r.is_err(), "the {who} was let send a skill goal: {r:?}");
            // Straight up, as fast as the sim allows, for a second.
            for seq in 0..20 {
                let a = Action {
                    header: Header {
                        seq,
                        ..Header::new(who)
                    },
                    dz: 0.05,
                    ..Default::default()
                };
                let _ = s.put(keys.sim_cmd(), encode(&a)).await;
                tokio::time::sleep(Duration::from_millis(50)).await;
            }
        }
        let after: WorldState = bus::get(&user, &keys.sim_state(), Duration::from_secs(5))
            .await
            .unwrap();
        assert_eq!(
            after.ee_pose, before.ee_pose,
            "the robot moved on an unauthorised command"
        );
        assert!(after.tick > before.tick, "the sim kept running");
        let _ = intruder.close().await;

        // No certificate at all: no connection.
        let nocert = args_with(&dir.join("nocert.json5"))
            .open(Role::Client)
            .await;
        assert!(nocert.is_err(), "a client without a certificate connected");
        let _ = user.close().await;
    });

    // The authorised user's instruction runs through planner → skills → sim.
    let t = Instant::now();
    let out = loop {
        let out = Command::new(sayzen_bin())
            .args([
                "instruct",
                "put the blue block in the green bowl",
                "--success",
                "in(blue block, green bowl)",
                "--wait",
                "--json",
                "-c",
            ])
            .arg(dir.join("user.json5"))
            .output()
            .unwrap();
        if out.status.code() != Some(3) || t.elapsed() > Duration::from_secs(60) {
            break out;
        }
        std::thread::sleep(Duration::from_secs(1));
    };
    let logs: String = ["router", "sim", "skills", "planner"]
        .iter()
        .map(|n| {
            format!(
                "--- {n}\n{}",
                std::fs::read_to_string(dir.join(format!("{n}.log"))).unwrap_or_default()
            )
        })
        .collect();
    assert!(
        out.status.success(),
        "instruct: {}\n{}\n{logs}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    drop(actors);
}
