//! The particle filter's parameters (`config/nodes/localisation.toml`, table `[localisation]`),
//! named as AMCL names them where AMCL has the same one, each checked with its field named.

use serde::{Deserialize, Serialize};

/// The global search's finest heading step [rad] (0.5°: 720 headings).
const MIN_SEARCH_STEP_THETA: f64 = 0.5 * std::f64::consts::PI / 180.0;

/// The parameters of [`crate::ParticleFilter`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LocalisationConfig {
    /// Fewest particles KLD sampling keeps (AMCL `min_particles`).
    pub min_particles: usize,
    /// Most particles, also the number a global localisation starts with (AMCL `max_particles`).
    pub max_particles: usize,
    /// KLD sampling: the bound on the error between the sampled and the true distribution (AMCL `kld_err`).
    pub kld_err: f64,
    /// KLD sampling: the upper standard normal quantile of 1 − δ (AMCL `kld_z`).
    pub kld_z: f64,
    /// KLD histogram cell edge in x and y [m].
    pub bin_xy: f64,
    /// KLD histogram cell in heading [rad].
    pub bin_theta: f64,
    /// Odometry noise: rotation from rotation [rad/rad] (AMCL `odom_alpha1`).
    pub alpha_rot_rot: f64,
    /// Rotation from translation [rad/m] (`odom_alpha2`): covers a steering bias, whose heading
    /// error grows with the distance driven.
    pub alpha_rot_trans: f64,
    /// Translation from translation [m/m] (`odom_alpha3`): covers wheel slip.
    pub alpha_trans_trans: f64,
    /// Translation from rotation [m/rad] (`odom_alpha4`).
    pub alpha_trans_rot: f64,
    /// Beams of a scan used per update, spread evenly over it (AMCL `max_beams`).
    pub beams: usize,
    /// Standard deviation of a beam end's distance to the nearest obstacle [m] (AMCL `sigma_hit`).
    pub sigma_hit: f64,
    /// The same while localising globally or lost [m]: a wider likelihood, so that the particles
    /// near the true pose (but 10 cm or 10° off it) outweigh lucky ones elsewhere.
    pub sigma_hit_global: f64,
    /// Weight of the hit part of the beam model (AMCL `z_hit`).
    pub z_hit: f64,
    /// Weight of the uniform part (AMCL `z_rand`): a beam that hits something not on the map.
    pub z_rand: f64,
    /// Beams are not independent: each one's log-likelihood counts this much (1: a product of
    /// independent beams, overconfident; AMCL's cube sum serves the same end).
    pub beam_weight: f64,
    /// Adaptive tempering: the beam weight is lowered for a scan where it would leave fewer
    /// than this share of the particles effective (0: never).
    pub min_ess: f64,
    /// Corrections over which a beam's weight grows to `beam_weight` after the particles were
    /// spread (an initial pose, a global start): annealing, so a wide cloud does not collapse on
    /// the first scan.
    pub anneal_updates: usize,
    /// Update after this much translation since the last update [m] (AMCL `update_min_d`).
    pub update_min_d: f64,
    /// Or this much rotation [rad] (AMCL `update_min_a`).
    pub update_min_a: f64,
    /// Resample after this many updates (AMCL `resample_interval`).
    pub resample_interval: usize,
    /// Averaging rate of the long-term likelihood (AMCL `recovery_alpha_slow`; 0: no recovery particles).
    pub recovery_alpha_slow: f64,
    /// Averaging rate of the short-term likelihood (AMCL `recovery_alpha_fast`).
    pub recovery_alpha_fast: f64,
    /// Random particles come in only while the fit (short- over long-term likelihood) is below
    /// this, in proportion to how far below (1 − fit / recovery_fit).
    pub recovery_fit: f64,
    /// Standard deviation of an initial pose's position [m], where the initial pose gives none.
    pub initial_sigma_xy: f64,
    /// Standard deviation of an initial pose's heading [rad].
    pub initial_sigma_theta: f64,
    /// Random particles are drawn where the map leaves at least this much room [m].
    pub free_clearance: f64,
    /// Global scan matching (a global start, a lost filter): its lattice's positions lie this far
    /// apart over the free space [m], rounded to whole cells of the map and at least one (0: no
    /// search, the particles spread at random as AMCL does).
    pub search_step: f64,
    /// Its headings lie this far apart [rad] (0.5° to π).
    pub search_step_theta: f64,
    /// Beams of the scan it scores each lattice pose with, spread evenly (at least 8).
    pub search_beams: usize,
    /// Distinct best poses it keeps, each seeding particles (1 to `max_particles`).
    pub search_hypotheses: usize,
    /// Seed of the filter's generator.
    pub seed: u64,
}

impl Default for LocalisationConfig {
    /// The shipped parameters (`config/nodes/localisation.toml` holds the same).
    fn default() -> Self {
        Self {
            min_particles: 300,
            max_particles: 5000,
            kld_err: 0.02,
            kld_z: 2.33,
            bin_xy: 0.1,
            bin_theta: 5f64.to_radians(),
            alpha_rot_rot: 0.1,
            alpha_rot_trans: 0.15,
            alpha_trans_trans: 0.08,
            alpha_trans_rot: 0.02,
            beams: 180,
            sigma_hit: 0.05,
            sigma_hit_global: 0.2,
            z_hit: 0.9,
            z_rand: 0.3,
            beam_weight: 1.0,
            min_ess: 0.05,
            anneal_updates: 10,
            update_min_d: 0.02,
            update_min_a: 0.02,
            resample_interval: 1,
            recovery_alpha_slow: 0.001,
            recovery_alpha_fast: 0.1,
            recovery_fit: 0.8,
            initial_sigma_xy: 0.25,
            initial_sigma_theta: 0.25,
            free_clearance: 0.15,
            search_step: 0.2,
            search_step_theta: 5f64.to_radians(),
            search_beams: 36,
            search_hypotheses: 40,
            seed: 1,
        }
    }
}

impl LocalisationConfig {
    /// Checks every number, naming the field (`localisation.<field>`).
    pub fn validate(&self) -> Result<(), String> {
        let err = |f: &str, why: String| Err(format!("localisation.{f}: {why}"));
        if self.min_particles == 0 {
            return err("min_particles", "must be at least 1".into());
        }
        if self.max_particles < self.min_particles {
            return err("max_particles", format!("must be at least min_particles ({}), got {}", self.min_particles, self.max_particles));
        }
        if self.beams == 0 {
            return err("beams", "must be at least 1".into());
        }
        if self.search_step > 0.0 && self.search_beams < crate::search::MIN_BEAMS {
            return err(
                "search_beams",
                format!("must be at least {} where search_step > 0, got {}", crate::search::MIN_BEAMS, self.search_beams),
            );
        }
        if self.search_step > 0.0 && !(1..=self.max_particles).contains(&self.search_hypotheses) {
            return err(
                "search_hypotheses",
                format!("must be 1 to max_particles ({}), got {}", self.max_particles, self.search_hypotheses),
            );
        }
        if !(self.search_step_theta.is_finite() && (MIN_SEARCH_STEP_THETA..=std::f64::consts::PI).contains(&self.search_step_theta)) {
            return err("search_step_theta", format!("must be in [0.5 deg, pi] [rad], got {}", self.search_step_theta));
        }
        if self.resample_interval == 0 {
            return err("resample_interval", "must be at least 1".into());
        }
        for (f, v) in [
            ("kld_err", self.kld_err),
            ("kld_z", self.kld_z),
            ("bin_xy", self.bin_xy),
            ("bin_theta", self.bin_theta),
            ("sigma_hit", self.sigma_hit),
            ("sigma_hit_global", self.sigma_hit_global),
            ("beam_weight", self.beam_weight),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return err(f, format!("must be a finite number > 0, got {v}"));
            }
        }
        for (f, v) in [
            ("alpha_rot_rot", self.alpha_rot_rot),
            ("alpha_rot_trans", self.alpha_rot_trans),
            ("alpha_trans_trans", self.alpha_trans_trans),
            ("alpha_trans_rot", self.alpha_trans_rot),
            ("z_hit", self.z_hit),
            ("z_rand", self.z_rand),
            ("update_min_d", self.update_min_d),
            ("update_min_a", self.update_min_a),
            ("initial_sigma_xy", self.initial_sigma_xy),
            ("initial_sigma_theta", self.initial_sigma_theta),
            ("free_clearance", self.free_clearance),
            ("search_step", self.search_step),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return err(f, format!("must be a finite number >= 0, got {v}"));
            }
        }
        if self.z_hit + self.z_rand <= 0.0 {
            return err("z_hit", "z_hit + z_rand must be > 0".into());
        }
        for (f, v) in [
            ("recovery_alpha_slow", self.recovery_alpha_slow),
            ("recovery_alpha_fast", self.recovery_alpha_fast),
            ("recovery_fit", self.recovery_fit),
            ("min_ess", self.min_ess),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return err(f, format!("must be in [0, 1], got {v}"));
            }
        }
        if self.recovery_alpha_slow > 0.0 && self.recovery_alpha_fast <= self.recovery_alpha_slow {
            return err("recovery_alpha_fast", "must exceed recovery_alpha_slow (the short-term average follows faster)".into());
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_holds_and_a_bad_field_is_named() {
        assert_eq!(LocalisationConfig::default().validate(), Ok(()));
        let bad = LocalisationConfig { max_particles: 10, ..Default::default() };
        assert!(bad.validate().unwrap_err().starts_with("localisation.max_particles"));
        let bad = LocalisationConfig { sigma_hit: f64::NAN, ..Default::default() };
        assert!(bad.validate().unwrap_err().starts_with("localisation.sigma_hit"));
        let bad = LocalisationConfig { recovery_alpha_fast: 0.0005, ..Default::default() };
        assert!(bad.validate().unwrap_err().starts_with("localisation.recovery_alpha_fast"));
        for (bad, field) in [
            (LocalisationConfig { search_step: -0.1, ..Default::default() }, "search_step"),
            (LocalisationConfig { search_step: f64::NAN, ..Default::default() }, "search_step"),
            (LocalisationConfig { search_step_theta: 1e-9, ..Default::default() }, "search_step_theta"),
            (LocalisationConfig { search_step_theta: f64::NAN, ..Default::default() }, "search_step_theta"),
            (LocalisationConfig { search_beams: 3, ..Default::default() }, "search_beams"),
            (LocalisationConfig { search_hypotheses: 0, ..Default::default() }, "search_hypotheses"),
            (LocalisationConfig { search_hypotheses: usize::MAX, ..Default::default() }, "search_hypotheses"),
        ] {
            let e = bad.validate().unwrap_err();
            assert!(e.starts_with(&format!("localisation.{field}:")), "{e}");
        }
        // with the search off, its counts are not asked for
        assert_eq!(LocalisationConfig { search_step: 0.0, search_beams: 0, search_hypotheses: 0, ..Default::default() }.validate(), Ok(()));
    }

    #[test]
    fn the_shipped_file_is_the_default() {
        let shipped: LocalisationConfig = merlin_presets::node_table(None, "localisation", merlin_presets::LOCALISATION).unwrap();
        assert_eq!(shipped, LocalisationConfig::default());
    }
}
