//! One simulated scenario end to end, as a user would run it: simulate, calibrate from the
//! simulated views (never the simulator's truth_calib.json unless asked, as a diagnostic),
//! reconstruct, evaluate against truth.json. The replica examples (table 9, the assessment
//! scenarios) are loops over this.
use std::path::PathBuf;

use crate::calib::run::{calibrate, write_calibration, CalibrateConfig};
use crate::error::Result;
use crate::pipeline::{reconstruct, ReconstructConfig, ReconstructOutcome};
use crate::sim::{simulate, SimOptions, Truth};

use super::{evaluate, Evaluation};

#[derive(Debug, Clone)]
pub struct ScenarioOptions {
    pub sim: SimOptions,
    /// Holds log.mcap, calib/, truth.json, calib.json and rec/.
    pub dir: PathBuf,
    /// Reconstruct the log and calibration an earlier run left in `dir`.
    pub reuse: bool,
    /// Reconstruct with the simulator's true calibration (separates calibration error from
    /// the rest; never what accuracy figures are quoted with).
    pub true_calib: bool,
}

pub struct ScenarioRun {
    pub truth: Truth,
    pub outcome: ReconstructOutcome,
    pub evaluation: Evaluation,
}

/// `configure` gets the truth (for e.g. the known speed) and the default reconstruction
/// configuration with the calibration and output paths set.
pub fn run_scenario(
    o: &ScenarioOptions,
    configure: impl FnOnce(&Truth, ReconstructConfig) -> ReconstructConfig,
) -> Result<ScenarioRun> {
    let dir = &o.dir;
    let reuse = o.reuse && dir.join("log.mcap").exists() && dir.join("calib.json").exists();
    if !reuse {
        simulate(&o.sim, dir, &mut |_, _| {})?;
        let calib = calibrate(&dir.join("calib"), &CalibrateConfig::default(), &mut |_| {})?;
        write_calibration(&calib.calibration, &dir.join("calib.json"))?;
    }
    let truth = Truth::load(&dir.join("truth.json"))?;
    let calib_name = if o.true_calib {
        "truth_calib.json"
    } else {
        "calib.json"
    };
    let base = ReconstructConfig {
        calib: Some(dir.join(calib_name)),
        out_dir: dir.join("rec"),
        ..ReconstructConfig::default()
    };
    let cfg = configure(&truth, base);
    let outcome = reconstruct(&dir.join("log.mcap"), &cfg, &mut |_| {})?;
    let evaluation = evaluate(&cfg.out_dir, &dir.join("truth.json"))?;
    Ok(ScenarioRun {
        truth,
        outcome,
        evaluation,
    })
}
