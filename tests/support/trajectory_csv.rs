//! Reading back `trajectory.csv` (the pipeline keeps its trajectory in memory; tests and examples
//! that only have the output folder need it from disk).
#![allow(dead_code)]
use std::path::Path;
use uwsld::report::TrajectorySample;

pub fn read_trajectory_csv(path: &Path) -> Vec<TrajectorySample> {
    let text = std::fs::read_to_string(path).expect("read trajectory.csv");
    text.lines()
        .skip(1)
        .filter(|l| !l.trim().is_empty())
        .map(|line| {
            let f: Vec<f64> = line
                .split(',')
                .take(11)
                .map(|v| v.parse().expect("number in trajectory.csv"))
                .collect();
            TrajectorySample {
                t_s: f[0],
                position: [f[1], f[2], f[3]],
                orientation: [f[4], f[5], f[6], f[7]],
                velocity: [f[8], f[9], f[10]],
            }
        })
        .collect()
}
