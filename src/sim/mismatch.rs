//! Model mismatch: the simulated vehicle differs from the vehicle the controller believes it
//! drives. The controller keeps the configuration's `[vehicle]` and `[controller]`; the plant
//! gets a changed copy of `[vehicle]` and `[plant]`, and the friction estimator on the bus
//! may report a wrong value. `tvgw suite` and `tvgw sweep` run the catalogue on each of
//! [`documented`] (docs/standard-tests.md, "Model mismatch").

use super::road::FrictionReport;
use super::standard::Bench;
use super::PlantParams;
use crate::can::map::SignalMap;
use crate::can::Network;
use crate::config::Config;
use crate::control::Mode;
use crate::vehicle::VehicleParams;

/// One way the car differs from the controller's model.
#[derive(Clone, Copy, Debug)]
pub struct Mismatch {
    /// A short name (the table's column).
    pub name: &'static str,
    /// What differs, for the docs and the table.
    pub what: &'static str,
    /// Changes the plant's copy of the vehicle and plant parameters.
    apply: fn(&mut VehicleParams, &mut PlantParams),
    /// What the friction estimator reports instead of the truth, if anything.
    pub friction: Option<FrictionReport>,
}

impl Mismatch {
    /// The name as one command-line word (`seed-2`, `other-tire`, `mu-reads-0-9`).
    pub fn slug(&self) -> String {
        super::standard::slug(self.name)
    }

    /// The plant's parameters for a controller configured with `config`.
    pub fn plant_of(&self, config: &Config) -> (VehicleParams, PlantParams) {
        let (mut v, mut p) = (config.vehicle.clone(), config.plant.clone());
        (self.apply)(&mut v, &mut p);
        (v, p)
    }

    /// The bench of controller `mode` on this vehicle.
    pub fn bench<'a>(
        &self,
        config: &'a Config,
        net: &'a Network,
        map: &'a SignalMap,
        mode: Mode,
    ) -> Bench<'a> {
        let (vehicle, plant) = self.plant_of(config);
        Bench {
            config,
            vehicle,
            plant,
            friction: self.friction,
            net,
            map,
            mode,
        }
    }
}

fn nominal(_: &mut VehicleParams, _: &mut PlantParams) {}

/// The next noise seed after the configured one (seed 2 by default): the seed vehicles move
/// with the configured seed, so that a suite run with another seed (`tvgw suite --seed`)
/// puts every vehicle of the set on noise it was not run on before.
fn seed_2(_: &mut VehicleParams, p: &mut PlantParams) {
    p.sensors.seed = p.sensors.seed.wrapping_add(1);
}

/// The configured seed + 2 (seed 3 by default), as [`seed_2`].
fn seed_3(_: &mut VehicleParams, p: &mut PlantParams) {
    p.sensors.seed = p.sensors.seed.wrapping_add(2);
}

/// 300 kg of payload behind the rear axle's line and high: +13 % mass, +15 % yaw inertia,
/// the C.G. 0.15 m further back (47 % front load instead of 53 %) and 0.08 m higher.
fn loaded(v: &mut VehicleParams, _: &mut PlantParams) {
    v.mass_kg += 300.0;
    v.yaw_inertia_kgm2 *= 1.15;
    v.cg_to_front_m += 0.15;
    v.cg_height_m += 0.08;
}

/// Another tire: 20 % less cornering stiffness, a peakier lateral curve (C 1.32 -> 1.45,
/// E -0.64 -> -0.2), more load sensitivity, 20 % less slip stiffness. The road's peak
/// friction stays the road's.
fn other_tire(_: &mut VehicleParams, p: &mut PlantParams) {
    let t = &mut p.tire;
    t.pky1 *= 0.8;
    t.pcy1 = 1.45;
    t.pey1 = -0.2;
    t.pdy2 = -0.2;
    t.pkx1 *= 0.8;
}

/// A quicker steering ratio than the controller assumes (15.3 against 17: the controller
/// reads 10 % less road-wheel angle than there is).
fn steering_ratio(v: &mut VehicleParams, _: &mut PlantParams) {
    v.steering_ratio *= 0.9;
}

/// A biased IMU: yaw rate +1 deg/s, lateral acceleration +0.3 m/s2 (a 1.75 deg tilt).
fn imu_bias(_: &mut VehicleParams, p: &mut PlantParams) {
    p.sensors.yaw_rate_bias_radps = 1f64.to_radians();
    p.sensors.lat_accel_bias_mps2 = 0.3;
}

/// The IMU's two biases of opposite sense: yaw rate +1 deg/s, lateral acceleration
/// -0.3 m/s2. In a left turn at speed u they add to the sideslip rate the sensors show,
/// a_y / u - r (-0.3 / u - 0.017 rad/s), where [`imu_bias`]'s partly cancel.
fn imu_bias_opposite(_: &mut VehicleParams, p: &mut PlantParams) {
    p.sensors.yaw_rate_bias_radps = 1f64.to_radians();
    p.sensors.lat_accel_bias_mps2 = -0.3;
}

/// A yaw-rate offset alone (+1 deg/s), the lateral accelerometer true.
fn yaw_rate_offset(_: &mut VehicleParams, p: &mut PlantParams) {
    p.sensors.yaw_rate_bias_radps = 1f64.to_radians();
}

/// The documented set, nominal first.
pub fn documented() -> Vec<Mismatch> {
    vec![
        Mismatch {
            name: "nominal",
            what: "the car is the controller's model; the configured sensor noise seed (1)",
            apply: nominal,
            friction: None,
        },
        Mismatch {
            name: "seed 2",
            what: "the car is the controller's model; sensor noise seed 2 (the configured + 1)",
            apply: seed_2,
            friction: None,
        },
        Mismatch {
            name: "seed 3",
            what: "the car is the controller's model; sensor noise seed 3 (the configured + 2)",
            apply: seed_3,
            friction: None,
        },
        Mismatch {
            name: "loaded",
            what: "+300 kg, +15 % yaw inertia, C.G. 0.15 m back and 0.08 m up",
            apply: loaded,
            friction: None,
        },
        Mismatch {
            name: "other tire",
            what: "-20 % cornering and slip stiffness, peakier lateral curve",
            apply: other_tire,
            friction: None,
        },
        Mismatch {
            name: "steering ratio",
            what: "steering ratio 15.3 where the controller assumes 17",
            apply: steering_ratio,
            friction: None,
        },
        Mismatch {
            name: "IMU bias",
            what: "yaw rate +1 deg/s, lateral acceleration +0.3 m/s2",
            apply: imu_bias,
            friction: None,
        },
        Mismatch {
            name: "IMU bias opposite",
            what: "yaw rate +1 deg/s, lateral acceleration -0.3 m/s2",
            apply: imu_bias_opposite,
            friction: None,
        },
        Mismatch {
            name: "yaw-rate offset",
            what: "yaw rate +1 deg/s, lateral acceleration true",
            apply: yaw_rate_offset,
            friction: None,
        },
        Mismatch {
            name: "mu reads 0.9",
            what: "ROAD_FRICTION reports 0.9 whatever the road",
            apply: nominal,
            friction: Some(FrictionReport::Fixed(0.9)),
        },
        Mismatch {
            name: "mu reads 0.3",
            what: "ROAD_FRICTION reports 0.3 whatever the road",
            apply: nominal,
            friction: Some(FrictionReport::Fixed(0.3)),
        },
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_plant_changes_and_the_controller_does_not() {
        let config = Config::embedded();
        let net = Network::embedded();
        let map = SignalMap::embedded(&net).unwrap();
        let set = documented();
        assert_eq!(set[0].name, "nominal");
        for m in &set {
            let b = m.bench(&config, &net, &map, Mode::MpcCoupled);
            b.vehicle.validate().unwrap();
            b.plant.validate().unwrap();
            // The controller's model is the configuration's, whatever the plant.
            assert_eq!(b.config.vehicle, config.vehicle);
        }
        let find = |n: &str| set.iter().find(|m| m.name == n).unwrap();
        let (v, _) = find("loaded").plant_of(&config);
        assert_eq!(v.mass_kg, config.vehicle.mass_kg + 300.0);
        assert!((v.cg_to_front_m - config.vehicle.cg_to_front_m - 0.15).abs() < 1e-12);
        let (v, _) = find("steering ratio").plant_of(&config);
        assert!((v.steering_ratio - 15.3).abs() < 1e-9);
        let (_, p) = find("IMU bias").plant_of(&config);
        assert!((p.sensors.yaw_rate_bias_radps.to_degrees() - 1.0).abs() < 1e-12);
        let (_, p) = find("IMU bias opposite").plant_of(&config);
        assert!((p.sensors.yaw_rate_bias_radps.to_degrees() - 1.0).abs() < 1e-12);
        assert_eq!(p.sensors.lat_accel_bias_mps2, -0.3);
        let (_, p) = find("yaw-rate offset").plant_of(&config);
        assert!((p.sensors.yaw_rate_bias_radps.to_degrees() - 1.0).abs() < 1e-12);
        assert_eq!(p.sensors.lat_accel_bias_mps2, 0.0);
        let (_, p) = find("other tire").plant_of(&config);
        assert!(p.tire.pky1.abs() < config.plant.tire.pky1.abs());
        assert_eq!(find("seed 2").plant_of(&config).1.sensors.seed, 2);
        assert_eq!(find("seed 3").plant_of(&config).1.sensors.seed, 3);
        // Another configured seed moves the seed vehicles with it.
        let mut seven = config.clone();
        seven.plant.sensors.seed = 7;
        let seeds: Vec<u64> = ["nominal", "seed 2", "seed 3", "loaded"]
            .iter()
            .map(|n| find(n).plant_of(&seven).1.sensors.seed)
            .collect();
        assert_eq!(seeds, [7, 8, 9, 7]);
        assert_eq!(
            find("mu reads 0.9").friction,
            Some(FrictionReport::Fixed(0.9))
        );
    }
}
