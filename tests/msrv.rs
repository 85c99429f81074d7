//! The workspace's `rust-version` is true: not below any locked dependency's, and exactly
//! the highest of those and the workspace's own floor (the newest std API it uses).

use std::process::Command;

/// `u64::is_multiple_of` (Rust 1.87) is the newest std API the workspace itself uses.
const OWN_FLOOR: (u32, u32) = (1, 87);

fn parse(v: &str) -> (u32, u32) {
    let mut it = v
        .split('.')
        .map(|x| x.parse::<u32>().expect("a version number"));
    (it.next().unwrap(), it.next().unwrap_or(0))
}

/// The host's target triple, as `rustc -vV` prints it.
fn host_triple() -> String {
    let rustc = std::env::var("RUSTC").unwrap_or_else(|_| "rustc".into());
    let out = Command::new(rustc)
        .arg("-vV")
        .output()
        .expect("rustc -vV runs");
    String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .find_map(|l| l.strip_prefix("host: ").map(str::to_owned))
        .expect("rustc -vV names the host")
}

#[test]
fn rust_version_is_the_highest_of_the_locked_dependencies_and_our_own_floor() {
    // `--filter-platform` to the host: offline, cargo has only the packages the build
    // downloaded, which are this platform's. Without it `cargo metadata` wants every
    // platform's packages of the lock file (android_system_properties and the like) and
    // fails on a fresh machine whose cache holds only what the build fetched.
    let out = Command::new(env!("CARGO"))
        .args(["metadata", "--format-version", "1", "--locked", "--offline"])
        .args(["--filter-platform", &host_triple()])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("cargo metadata runs");
    assert!(
        out.status.success(),
        "cargo metadata: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let m: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let members: Vec<&str> = m["workspace_members"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    let used: std::collections::HashSet<&str> = m["resolve"]["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| n["id"].as_str().unwrap())
        .collect();
    let mut highest = ((0, 0), String::new());
    let mut ours = Vec::new();
    for p in m["packages"].as_array().unwrap() {
        let id = p["id"].as_str().unwrap();
        if members.contains(&id) {
            assert!(
                p["rust_version"].is_string(),
                "{} must declare rust-version.workspace = true",
                p["name"]
            );
        }
        let Some(rv) = p["rust_version"].as_str() else {
            continue;
        };
        if members.contains(&id) {
            ours.push(parse(rv));
        } else if used.contains(id) && parse(rv) > highest.0 {
            highest = (
                parse(rv),
                format!(
                    "{} {}",
                    p["name"].as_str().unwrap(),
                    p["version"].as_str().unwrap()
                ),
            );
        }
    }
    let want = highest.0.max(OWN_FLOOR);
    assert_eq!(
        ours.len(),
        members.len(),
        "every workspace member declares it"
    );
    for v in ours {
        assert_eq!(v, want, "workspace rust-version {v:?}; the locked dependencies need {:?} ({}), the workspace's own code {OWN_FLOOR:?}", highest.0, highest.1);
    }
}
