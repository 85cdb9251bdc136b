//! Running the `uwsld` binary from integration tests.
#![allow(dead_code)]
use std::process::Command;

/// Exit code, stdout and stderr of `uwsld ARGS`.
pub fn uwsld(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_uwsld"))
        .args(args)
        .output()
        .expect("run uwsld");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}
