//! Shared helpers of the cross-actor and cross-process tests in `tests/tests/`.

use std::net::TcpListener;
use std::path::PathBuf;
use std::process::Child;

/// A loopback TCP port that was free a moment ago.
pub fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .unwrap_or(17447)
}

/// The `sayzen` binary built beside this test (`cargo build -p sayzen` builds it; the
/// test script does so before testing).
pub fn sayzen_bin() -> PathBuf {
    let exe = std::env::current_exe().unwrap_or_default();
    let dir = exe
        .parent()
        .and_then(|d| d.parent())
        .map(PathBuf::from)
        .unwrap_or_default();
    let bin = dir.join("sayzen");
    assert!(
        bin.exists(),
        "{} not found: run `cargo build -p sayzen` first",
        bin.display()
    );
    bin
}

/// A fresh temporary folder for one test.
pub fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sayzen-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

/// `sayzen verify --json FILE`: its exit code and the JSON document it printed.
pub fn verify_json(file: &std::path::Path) -> (Option<i32>, serde_json::Value) {
    let out = std::process::Command::new(sayzen_bin())
        .args(["verify", "--json"])
        .arg(file)
        .output()
        .expect("run sayzen verify");
    let v = serde_json::from_slice(&out.stdout).expect("verify prints one JSON document");
    (out.status.code(), v)
}

/// The repository root.
pub fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Sends SIGINT (what Ctrl-C sends) to process `pid`.
pub fn interrupt(pid: u32) {
    // SAFETY: kill(2) with a pid this test started and a valid signal number.
    unsafe {
        libc::kill(pid as libc::pid_t, libc::SIGINT);
    }
}

/// A named actor process of a test.
pub struct Proc {
    /// Its name in the test (and its log file's).
    pub name: String,
    /// The process.
    pub child: Child,
    /// Where its stderr goes, when the test keeps it.
    pub log: Option<PathBuf>,
}

impl Proc {
    /// For a failing test: whether the process still ran, and the end of its log.
    fn report(&mut self) {
        let state = match self.child.try_wait() {
            Ok(Some(status)) => format!("had ended: {status}"),
            Ok(None) => "was still running".to_string(),
            Err(e) => format!("could not be asked: {e}"),
        };
        eprintln!("--- {} (pid {}) {state}", self.name, self.child.id());
        let Some(text) = self
            .log
            .as_ref()
            .and_then(|l| std::fs::read_to_string(l).ok())
        else {
            return;
        };
        let lines: Vec<&str> = text.lines().collect();
        for l in &lines[lines.len().saturating_sub(12)..] {
            eprintln!("    {l}");
        }
    }
}

/// The processes of a test, killed (SIGKILL) and reaped when dropped, so that a failing
/// test leaves none behind.
#[derive(Default)]
pub struct Procs(pub Vec<Proc>);

impl Procs {
    /// A guard of one process already started.
    pub fn one(name: &str, child: Child) -> Procs {
        let mut p = Procs::default();
        p.adopt(name, child);
        p
    }

    /// Keeps a process started elsewhere under `name`.
    pub fn adopt(&mut self, name: &str, child: Child) {
        self.0.push(Proc {
            name: name.into(),
            child,
            log: None,
        });
    }

    /// Starts `sayzen ARGS` as `name`, its stderr in `DIR/<name>.log`.
    pub fn spawn(&mut self, name: &str, args: &[&str], dir: &std::path::Path) {
        let path = dir.join(format!("{name}.log"));
        let log = std::fs::File::create(&path).expect("a log file");
        let child = std::process::Command::new(sayzen_bin())
            .args(args)
            .stdout(std::process::Stdio::null())
            .stderr(log)
            .spawn()
            .expect("start an actor");
        self.0.push(Proc {
            name: name.into(),
            child,
            log: Some(path),
        });
    }

    /// The process id of `name`.
    pub fn pid(&self, name: &str) -> u32 {
        self.0
            .iter()
            .find(|p| p.name == name)
            .expect(name)
            .child
            .id()
    }

    /// SIGKILL, and reap.
    pub fn kill(&mut self, name: &str) {
        let i = self.0.iter().position(|p| p.name == name).expect(name);
        let mut p = self.0.remove(i);
        let _ = p.child.kill();
        let _ = p.child.wait();
    }

    /// Ctrl-C, and wait (at most 15 s) for the end.
    pub fn stop(&mut self, name: &str) {
        let i = self.0.iter().position(|p| p.name == name).expect(name);
        let mut p = self.0.remove(i);
        interrupt(p.child.id());
        let t = std::time::Instant::now();
        while t.elapsed() < std::time::Duration::from_secs(15) {
            if let Ok(Some(_)) = p.child.try_wait() {
                return;
            }
            std::thread::sleep(std::time::Duration::from_millis(100));
        }
        let _ = p.child.kill();
        let _ = p.child.wait();
        panic!("{name} did not stop on Ctrl-C");
    }
}

impl Drop for Procs {
    fn drop(&mut self) {
        let failing = std::thread::panicking();
        for p in &mut self.0 {
            if failing {
                p.report();
            }
            let _ = p.child.kill();
            let _ = p.child.wait();
        }
    }
}

/// Polls `f` every 200 ms until it gives a value; panics after `secs` naming `what`.
pub async fn wait_for<T>(what: &str, secs: u64, mut f: impl AsyncFnMut() -> Option<T>) -> T {
    let t = std::time::Instant::now();
    loop {
        if let Some(v) = f().await {
            return v;
        }
        assert!(
            t.elapsed() < std::time::Duration::from_secs(secs),
            "timed out waiting for {what}"
        );
        tokio::time::sleep(std::time::Duration::from_millis(200)).await;
    }
}

/// Session ids of the live actors under `alive/<actor>/*`, sorted.
pub async fn alive(s: &zenoh::Session, keys: &sayzen_schemas::Keys, actor: &str) -> Vec<String> {
    let pattern = keys.alive(actor, "*");
    let timeout = std::time::Duration::from_secs(1);
    let tokens = sayzen::bus::live_tokens(s, &pattern, timeout)
        .await
        .unwrap_or_default();
    tokens
        .iter()
        .filter_map(|k| k.rsplit('/').next().map(str::to_string))
        .collect()
}

/// The hub session of a test: listening on `endpoint`, every actor process connects to
/// it.
pub async fn hub(endpoint: &str) -> zenoh::Session {
    sayzen::net::ZenohArgs::loopback(&[endpoint], &[])
        .open(sayzen::net::Role::Member)
        .await
        .expect("open the hub session")
}

/// Sends an instruction to the planner; returns its plan id.
pub async fn instruct(
    s: &zenoh::Session,
    keys: &sayzen_schemas::Keys,
    text: &str,
    success: &[&str],
) -> String {
    let ins = sayzen_schemas::Instruction {
        header: sayzen_schemas::Header::new("test"),
        text: text.into(),
        success: success.iter().map(|p| p.to_string()).collect(),
    };
    let key = keys.planner_instruct();
    let timeout = std::time::Duration::from_secs(10);
    let r: sayzen_schemas::InstructReply = sayzen::bus::request(s, &key, &ins, timeout)
        .await
        .expect("instruct");
    r.plan_id.expect("a plan id")
}
