//! `point_reach` (debug): move a point mass in a 1 m square to a target disc.
//!
//! Action (2): x and y velocity targets, 1 m/s at |a| = 1. Observation (4): position xy,
//! velocity xy. phi(s) = position xy; g = target xy; success when ||phi(s) - g|| <= 0.05 m.
//! Reset: start and target uniform in [-0.4, 0.4]^2, at least 0.15 m apart.

use super::Registered;
use crate::env::scene;
use crate::env::{EnvError, GoalObs, GoalSpace, Task, TaskInfo};
use crate::mujoco::{Data, Model, ObjType};
use crate::rng::Rng;

pub const NAME: &str = "point_reach";
const SCENE: &str = "point_reach.xml";
const SUBSTEPS: usize = 5;
const HALF_EXTENT: f64 = 0.4;
const MIN_START_DISTANCE: f64 = 0.15;
const EPS: f64 = 0.05;

pub struct PointReach {
    model: Model,
    site: usize,
    target_mocap: usize,
}

impl PointReach {
    pub fn new() -> Result<Self, EnvError> {
        let model = scene::load_scene(SCENE)?;
        let site = model.id(ObjType::Site, "point")?;
        let target = model.id(ObjType::Body, "target")?;
        let target_mocap = model
            .body_mocapid(target)
            .ok_or_else(|| EnvError::Invalid(format!("{SCENE}: body 'target' must be mocap")))?;
        Ok(PointReach {
            model,
            site,
            target_mocap,
        })
    }

    fn target(data: &Data, mocap: usize) -> [f64; 2] {
        let p = &data.mocap_pos()[3 * mocap..3 * mocap + 2];
        [p[0], p[1]]
    }
}

impl Task for PointReach {
    fn info(&self) -> TaskInfo {
        TaskInfo {
            name: NAME,
            summary: "debug: a point mass moves to a target disc in a 1 m square",
            obs_dim: 4,
            goal_dim: 2,
            action_dim: 2,
            observation_layout: vec![("position_xy", 2), ("velocity_xy", 2)],
            success_rule: "phi(s) = point xy, g = target xy; success when ||phi(s) - g|| <= eps"
                .into(),
            randomisation: "start and target uniform in [-0.4, 0.4]^2 m, at least 0.15 m apart"
                .into(),
            eps: EPS,
            substeps: SUBSTEPS,
            timestep: self.model.timestep(),
            debug: true,
            scene: SCENE,
            paper_state: None,
            rlbench_success: ("- (debug task)", None),
        }
    }

    fn model(&self) -> &Model {
        &self.model
    }

    fn goal_space(&self) -> GoalSpace {
        GoalSpace::new(2, EPS)
    }

    fn reset(&mut self, data: &mut Data, rng: &mut Rng) -> Result<(), EnvError> {
        let mut draw = || scene::uniform_in_box(rng, &[-HALF_EXTENT; 2], &[HALF_EXTENT; 2]);
        let start = draw();
        let target = loop {
            let t = draw();
            if (t[0] - start[0]).hypot(t[1] - start[1]) >= MIN_START_DISTANCE {
                break t;
            }
        };
        data.qpos_mut().copy_from_slice(&start);
        let m = self.target_mocap;
        data.mocap_pos_mut()[3 * m..3 * m + 2].copy_from_slice(&target);
        data.forward()?;
        Ok(())
    }

    fn apply_action(&mut self, data: &mut Data, action: &[f64]) -> Result<(), EnvError> {
        data.ctrl_mut().copy_from_slice(action);
        Ok(())
    }

    fn set_goal(&mut self, data: &mut Data, goal: &[f32]) -> Result<(), EnvError> {
        let m = self.target_mocap;
        for (dst, &g) in data.mocap_pos_mut()[3 * m..3 * m + 2].iter_mut().zip(goal) {
            *dst = f64::from(g);
        }
        Ok(())
    }

    fn observe(&self, data: &Data) -> GoalObs {
        let p = data.site_pos(self.site);
        let v = data.qvel();
        let t = Self::target(data, self.target_mocap);
        GoalObs {
            observation: vec![p[0] as f32, p[1] as f32, v[0] as f32, v[1] as f32],
            achieved_goal: vec![p[0] as f32, p[1] as f32],
            desired_goal: vec![t[0] as f32, t[1] as f32],
        }
    }
}

/// The task's registry entry (a debug task: no oracle).
pub const REGISTERED: Registered = Registered {
    name: NAME,
    build: |_cfg| Ok(Box::new(PointReach::new()?)),
    oracle: None,
};
