//! Sensor streams for the fusion tests straight from the simulator's motion and sensor models
//! (no rendering): the simulator is the independent truth.
#![allow(dead_code)]
use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};
use uwsld::log::Message;
use uwsld::nav::fusion::FusionInputs;
use uwsld::nav::sync::{dvl_from_messages, imu_from_messages, poses_from_messages};
use uwsld::nav::{DvlSample, ImuSample, Pose, VisualDisplacement};
use uwsld::sim::sensors::{self, ImuTruth};
use uwsld::sim::{plan, Plan, SimOptions};

pub struct Run {
    pub plan: Plan,
    pub imu: Vec<ImuSample>,
    pub dvl: Vec<DvlSample>,
    pub truth: Vec<Pose>,
    pub imu_truth: ImuTruth,
    pub t0: f64,
    pub t1: f64,
}

/// Pipeline A's motion and sensors over [t0, t1] s of sim time; `noise_free` zeroes every
/// sensor error.
pub fn run(seed: u64, t0: f64, t1: f64, noise_free: bool) -> Run {
    let mut plan = plan(&SimOptions::named("pipeline-a", seed)).expect("plan");
    if noise_free {
        let imu = &mut plan.cfg.imu;
        imu.gyro_noise_density = 0.0;
        imu.gyro_random_walk = 0.0;
        imu.accel_noise_density = 0.0;
        imu.accel_random_walk = 0.0;
        imu.gyro_turn_on_bias_deg_s = 0.0;
        imu.accel_turn_on_bias_m_s2 = 0.0;
        let dvl = &mut plan.cfg.dvl;
        dvl.noise_const_m_s = 0.0;
        dvl.noise_prop = 0.0;
        dvl.bias_prop_max = 0.0;
        dvl.dropout_prob = 0.0;
    }
    let cfg = &plan.cfg;
    let (imu_msgs, imu_truth) = sensors::imu_samples(&cfg.imu, &plan.traj, t0, t1, seed);
    let (dvl_msgs, _) = sensors::dvl_samples(
        &cfg.dvl,
        &plan.traj,
        &plan.scene,
        &plan.t_base_dvl,
        cfg.motion.speed_m_s,
        t0,
        t1,
        seed,
    );
    let gt = sensors::ground_truth_poses(&plan.traj, 100.0, t0, t1);
    let imu_msgs: Vec<Message> = imu_msgs.into_iter().map(Message::Imu).collect();
    let dvl_msgs: Vec<Message> = dvl_msgs.into_iter().map(Message::Dvl).collect();
    let gt: Vec<Message> = gt.into_iter().map(Message::Pose).collect();
    let (imu, _) = imu_from_messages(&imu_msgs, "/imu/data");
    let (dvl, _) = dvl_from_messages(&dvl_msgs, "/dvl/data");
    Run {
        imu,
        dvl,
        truth: poses_from_messages(&gt),
        imu_truth,
        plan,
        t0,
        t1,
    }
}

/// The simulator's camera mounting (looking straight down).
pub fn t_imu_camera(run: &Run) -> Isometry3<f64> {
    uwsld::sim::render::t_base_camera(&run.plan.cfg)
}

impl Run {
    pub fn inputs<'a>(&'a self, visual: &'a [VisualDisplacement]) -> FusionInputs<'a> {
        FusionInputs {
            imu: &self.imu,
            dvl: &self.dvl,
            visual,
            t_imu_dvl: self.plan.t_base_dvl,
            t_imu_camera: t_imu_camera(self),
            time_offset_camera_imu_s: self.plan.cfg.camera.time_offset_camera_imu_s,
        }
    }

    /// Removes the DVL pings in [a, b] s of sim time (an outage).
    pub fn drop_dvl(&mut self, a: f64, b: f64) {
        self.dvl.retain(|d| {
            let t = sensors::sim_time(d.stamp_ns);
            t < a || t > b
        });
    }

    /// Camera pose in the sim world at sim time t.
    pub fn camera_pose(&self, t: f64) -> Isometry3<f64> {
        self.plan.traj.pose(t) * t_imu_camera(self)
    }

    /// Visual displacements from the true camera motion plus noise of the stated covariance:
    /// a keyframe every `every` frames at `fps`, every frame tracked against the latest
    /// keyframe (the next keyframe too, so the measurements chain). Stamped on the camera
    /// clock, as the simulator stamps images: t_camera = t_imu − offset.
    pub fn visual(
        &self,
        fps: f64,
        every: usize,
        sigma_t: f64,
        sigma_r: f64,
        seed: u64,
    ) -> Vec<VisualDisplacement> {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let n = Normal::new(0.0, 1.0).unwrap();
        let mut g = || n.sample(&mut rng);
        let frames = ((self.t1 - self.t0 - 0.1) * fps) as usize;
        let t_of = |i: usize| self.t0 + 0.05 + i as f64 / fps;
        let offset = self.plan.cfg.camera.time_offset_camera_imu_s;
        let mut out = Vec::new();
        let mut key = 0usize;
        for i in 1..frames {
            let (a, b) = (t_of(key), t_of(i));
            let rel = self.camera_pose(a).inverse() * self.camera_pose(b);
            let dt = Vector3::new(g(), g(), g()) * sigma_t;
            let dr = Vector3::new(g(), g(), g()) * sigma_r;
            out.push(VisualDisplacement {
                tilt_jacobian: nalgebra::Matrix3x2::zeros(),
                from_ns: sensors::stamp_ns(a - offset),
                to_ns: sensors::stamp_ns(b - offset),
                translation_m: rel.translation.vector + dt,
                rotation: rel.rotation * UnitQuaternion::from_scaled_axis(dr),
                translation_cov: Matrix3::identity() * sigma_t * sigma_t,
                rotation_sigma_rad: Vector3::repeat(sigma_r),
                inliers: 50,
            });
            if i % every == 0 {
                key = i;
            }
        }
        out
    }
}

pub fn identity() -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::identity(), UnitQuaternion::identity())
}
