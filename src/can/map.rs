//! The controller's logical inputs and outputs bound to DBC signals (`dbc/tvgw.map.toml`).
//!
//! A binding names a message and a signal and how a DBC value becomes SI:
//! `si = dbc_value * scale`. `scale` may be written in the map; when it is not, it follows from
//! the DBC signal's unit (`deg` -> rad: pi/180, `deg/s`, `rpm`, `g`, `kNm`, ...), and a unit
//! that does not fit the logical signal's quantity is an error. Loading a map against a
//! network checks every binding, so the same binary serves another vehicle's DBC by changing
//! only the map.

use std::collections::BTreeMap;

use serde::Deserialize;

use super::dbc::Network;

/// The map compiled into tvgw.
pub const EMBEDDED_MAP: &str = include_str!("../../dbc/tvgw.map.toml");
/// Name under which the embedded map reports errors.
pub const EMBEDDED_MAP_NAME: &str = "dbc/tvgw.map.toml (embedded)";

/// What a logical signal measures; decides which DBC units are acceptable.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Quantity {
    /// [rad/s]
    AngularRate,
    /// [rad]
    Angle,
    /// [m/s2]
    Acceleration,
    /// [Nm]
    Torque,
    /// [-] flags, enumerations, ratios
    Dimensionless,
    /// [us] (kept in microseconds, as the cycle time is counted)
    Microseconds,
}

impl Quantity {
    /// SI value of one DBC unit `unit`, or `None` when `unit` is not a unit of this quantity.
    pub fn scale_of(self, unit: &str) -> Option<f64> {
        const DEG: f64 = std::f64::consts::PI / 180.0;
        let u = unit.trim();
        let s = match self {
            Quantity::AngularRate => match u {
                "rad/s" => 1.0,
                "deg/s" | "°/s" => DEG,
                "rpm" | "1/min" => std::f64::consts::TAU / 60.0,
                _ => return None,
            },
            Quantity::Angle => match u {
                "rad" => 1.0,
                "deg" | "°" => DEG,
                _ => return None,
            },
            Quantity::Acceleration => match u {
                "m/s2" | "m/s^2" | "m/s²" => 1.0,
                "g" => 9.80665,
                _ => return None,
            },
            Quantity::Torque => match u {
                "Nm" | "N.m" | "N*m" | "N·m" => 1.0,
                "kNm" => 1000.0,
                _ => return None,
            },
            Quantity::Dimensionless => match u {
                "" | "-" | "1" => 1.0,
                "%" => 0.01,
                _ => return None,
            },
            Quantity::Microseconds => match u {
                "us" | "µs" => 1.0,
                "ms" => 1000.0,
                _ => return None,
            },
        };
        Some(s)
    }
}

macro_rules! logical {
    ($(#[$meta:meta])* $name:ident { $($(#[$vm:meta])* $v:ident = ($key:literal, $q:ident, $opt:literal)),* $(,)? }) => {
        $(#[$meta])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
        pub enum $name { $($(#[$vm])* $v),* }

        impl $name {
            /// Every variant, in declaration order (the order of the map's table).
            pub const ALL: &'static [$name] = &[$($name::$v),*];

            /// Key in the map file.
            pub fn name(self) -> &'static str {
                match self { $($name::$v => $key),* }
            }

            /// What it measures.
            pub fn quantity(self) -> Quantity {
                match self { $($name::$v => Quantity::$q),* }
            }

            /// Whether a map may leave it out.
            pub fn optional(self) -> bool {
                match self { $($name::$v => $opt),* }
            }

            /// Position in [`Self::ALL`].
            pub fn index(self) -> usize {
                self as usize
            }

            /// The variant whose map key is `key`.
            pub fn from_name(key: &str) -> Option<$name> {
                Self::ALL.iter().copied().find(|v| v.name() == key)
            }
        }
    };
}

/// The sensors the inputs come from, as bits: the gateway distrusts, and the simulated
/// vehicle reads, a sensor's inputs together.
pub mod sensor_group {
    /// Wheel-speed sensors.
    pub const WHEEL_SPEEDS: u32 = 1 << 0;
    /// Steering-angle sensor.
    pub const STEERING: u32 = 1 << 1;
    /// Yaw-rate and acceleration sensors.
    pub const IMU: u32 = 1 << 2;
    /// The driver's pedals.
    pub const DRIVER: u32 = 1 << 3;
    /// The inverters' torque, speed and fault reports.
    pub const MOTORS: u32 = 1 << 4;
    /// The friction estimator.
    pub const FRICTION: u32 = 1 << 5;
}

impl Input {
    /// The [`sensor_group`] bit of the sensor this input comes from.
    pub fn sensor_group(self) -> u32 {
        use Input::*;
        match self {
            WheelSpeedFl | WheelSpeedFr | WheelSpeedRl | WheelSpeedRr => sensor_group::WHEEL_SPEEDS,
            SteerWheelAngle | SteerWheelRate => sensor_group::STEERING,
            YawRate | LatAccel | LongAccel => sensor_group::IMU,
            DriverTorque | BrakePressed => sensor_group::DRIVER,
            MotorTorqueFl | MotorTorqueFr | MotorTorqueRl | MotorTorqueRr | MotorSpeedFl
            | MotorSpeedFr | MotorSpeedRl | MotorSpeedRr | MotorFaultFl | MotorFaultFr
            | MotorFaultRl | MotorFaultRr => sensor_group::MOTORS,
            FrictionCoeff | FrictionValid => sensor_group::FRICTION,
        }
    }
}

logical! {
    /// A logical input of the controller. SI units after scaling, ISO 8855 signs.
    Input {
        /// [rad/s] wheel speed front left
        WheelSpeedFl = ("wheel_speed_fl", AngularRate, false),
        /// [rad/s] wheel speed front right
        WheelSpeedFr = ("wheel_speed_fr", AngularRate, false),
        /// [rad/s] wheel speed rear left
        WheelSpeedRl = ("wheel_speed_rl", AngularRate, false),
        /// [rad/s] wheel speed rear right
        WheelSpeedRr = ("wheel_speed_rr", AngularRate, false),
        /// [rad] steering-wheel angle, left +
        SteerWheelAngle = ("steer_wheel_angle", Angle, false),
        /// [rad/s] steering-wheel rate, left +
        SteerWheelRate = ("steer_wheel_rate", AngularRate, false),
        /// [rad/s] yaw rate, CCW +
        YawRate = ("yaw_rate", AngularRate, false),
        /// [m/s2] lateral acceleration, left +
        LatAccel = ("lat_accel", Acceleration, false),
        /// [m/s2] longitudinal acceleration, forward +
        LongAccel = ("long_accel", Acceleration, false),
        /// [Nm] driver's total torque request at the wheels, drive +
        DriverTorque = ("driver_torque", Torque, false),
        /// [-] brake pedal pressed (non-zero)
        BrakePressed = ("brake_pressed", Dimensionless, false),
        /// [Nm] motor torque front left, drive +
        MotorTorqueFl = ("motor_torque_fl", Torque, false),
        /// [Nm] motor torque front right, drive +
        MotorTorqueFr = ("motor_torque_fr", Torque, false),
        /// [Nm] motor torque rear left, drive +
        MotorTorqueRl = ("motor_torque_rl", Torque, false),
        /// [Nm] motor torque rear right, drive +
        MotorTorqueRr = ("motor_torque_rr", Torque, false),
        /// [rad/s] motor speed front left
        MotorSpeedFl = ("motor_speed_fl", AngularRate, false),
        /// [rad/s] motor speed front right
        MotorSpeedFr = ("motor_speed_fr", AngularRate, false),
        /// [rad/s] motor speed rear left
        MotorSpeedRl = ("motor_speed_rl", AngularRate, false),
        /// [rad/s] motor speed rear right
        MotorSpeedRr = ("motor_speed_rr", AngularRate, false),
        /// [-] inverter fault front left (non-zero)
        MotorFaultFl = ("motor_fault_fl", Dimensionless, false),
        /// [-] inverter fault front right (non-zero)
        MotorFaultFr = ("motor_fault_fr", Dimensionless, false),
        /// [-] inverter fault rear left (non-zero)
        MotorFaultRl = ("motor_fault_rl", Dimensionless, false),
        /// [-] inverter fault rear right (non-zero)
        MotorFaultRr = ("motor_fault_rr", Dimensionless, false),
        /// [-] tire-road friction coefficient (optional: a configured default replaces it)
        FrictionCoeff = ("friction_coeff", Dimensionless, true),
        /// [-] friction coefficient is valid (non-zero; optional, with `friction_coeff`)
        FrictionValid = ("friction_valid", Dimensionless, true),
    }
}

logical! {
    /// A logical output of the gateway. SI units before scaling (cycle time in us).
    Output {
        /// [Nm] torque request front left, drive +
        TorqueRequestFl = ("torque_request_fl", Torque, false),
        /// [Nm] torque request front right, drive +
        TorqueRequestFr = ("torque_request_fr", Torque, false),
        /// [Nm] torque request rear left, drive +
        TorqueRequestRl = ("torque_request_rl", Torque, false),
        /// [Nm] torque request rear right, drive +
        TorqueRequestRr = ("torque_request_rr", Torque, false),
        /// [-] gateway state, `can::status::STATE_*`
        StatusState = ("status_state", Dimensionless, false),
        /// [-] fault bits, `can::status::FAULT_*`
        StatusFaults = ("status_faults", Dimensionless, false),
        /// [rad/s] desired yaw rate, CCW +
        StatusYawRateRef = ("status_yaw_rate_ref", AngularRate, false),
        /// [Nm] yaw moment demand, CCW +
        StatusYawMomentReq = ("status_yaw_moment_req", Torque, false),
        /// [-] largest estimated tire utilisation
        StatusRho2Max = ("status_rho2_max", Dimensionless, false),
        /// [us] execution time of the previous cycle
        StatusCycleTimeUs = ("status_cycle_time_us", Microseconds, false),
    }
}

/// One logical signal's place in the network: `si = dbc_value * scale`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Binding {
    /// Index into [`Network::messages`].
    pub message: usize,
    /// Index into that message's signals.
    pub signal: usize,
    /// [SI unit / DBC unit] SI = DBC value * scale.
    pub scale: f64,
}

impl Binding {
    /// SI value of a decoded DBC value.
    #[inline]
    pub fn to_si(&self, dbc_value: f64) -> f64 {
        dbc_value * self.scale
    }

    /// DBC value of an SI value (for encoding).
    #[inline]
    pub fn from_si(&self, si: f64) -> f64 {
        si / self.scale
    }
}

/// A map that cannot be used. Every variant names the file and the key.
#[derive(Debug, thiserror::Error)]
pub enum MapError {
    /// The file could not be read.
    #[error("{file}: cannot read: {error}")]
    Io {
        file: String,
        #[source]
        error: std::io::Error,
    },
    /// Not TOML, or not the map's shape.
    #[error("{file}: {detail}")]
    Syntax { file: String, detail: String },
    /// A bad entry: unknown key, missing binding, message or signal not in the network,
    /// scale that cannot be derived. `detail` names the message and signal.
    #[error("{file}: [{section}] {key}: {detail}")]
    Binding {
        file: String,
        section: &'static str,
        key: String,
        detail: String,
    },
}

fn binding_error(file: &str, section: &'static str, key: &str, detail: String) -> MapError {
    MapError::Binding {
        file: file.to_string(),
        section,
        key: key.to_string(),
        detail,
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MapFile {
    #[serde(default)]
    inputs: BTreeMap<String, Entry>,
    #[serde(default)]
    outputs: BTreeMap<String, Entry>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Entry {
    message: String,
    signal: String,
    scale: Option<f64>,
}

/// Every logical signal bound to the network it was loaded against.
#[derive(Clone, Debug, PartialEq)]
pub struct SignalMap {
    inputs: Vec<Option<Binding>>,
    outputs: Vec<Binding>,
}

impl SignalMap {
    /// Parse a map and check every binding against `net`; `source` names the file in errors.
    pub fn parse(toml_text: &str, source: &str, net: &Network) -> Result<SignalMap, MapError> {
        let file: MapFile = toml::from_str(toml_text).map_err(|e| MapError::Syntax {
            file: source.to_string(),
            detail: e.to_string(),
        })?;
        let mut inputs = vec![None; Input::ALL.len()];
        for (key, entry) in &file.inputs {
            let input = Input::from_name(key).ok_or_else(|| {
                binding_error(source, "inputs", key, "no such logical input".to_string())
            })?;
            inputs[input.index()] =
                Some(bind(source, "inputs", key, entry, input.quantity(), net)?);
        }
        for &i in Input::ALL {
            if inputs[i.index()].is_none() && !i.optional() {
                return Err(binding_error(
                    source,
                    "inputs",
                    i.name(),
                    "missing (required)".to_string(),
                ));
            }
        }
        let friction = (
            inputs[Input::FrictionCoeff.index()],
            inputs[Input::FrictionValid.index()],
        );
        if let (Some(_), None) | (None, Some(_)) = friction {
            let key = if friction.0.is_none() {
                Input::FrictionCoeff
            } else {
                Input::FrictionValid
            };
            return Err(binding_error(
                source,
                "inputs",
                key.name(),
                "missing (required)".to_string(),
            ));
        }
        let mut outputs = vec![None; Output::ALL.len()];
        for (key, entry) in &file.outputs {
            let output = Output::from_name(key).ok_or_else(|| {
                binding_error(source, "outputs", key, "no such logical output".to_string())
            })?;
            outputs[output.index()] =
                Some(bind(source, "outputs", key, entry, output.quantity(), net)?);
        }
        let mut out = Vec::with_capacity(outputs.len());
        for &o in Output::ALL {
            match outputs[o.index()] {
                Some(b) => out.push(b),
                None => {
                    return Err(binding_error(
                        source,
                        "outputs",
                        o.name(),
                        "missing (required)".to_string(),
                    ))
                }
            }
        }
        Ok(SignalMap {
            inputs,
            outputs: out,
        })
    }

    /// The map compiled into tvgw (`dbc/tvgw.map.toml`), checked against `net`.
    pub fn embedded(net: &Network) -> Result<SignalMap, MapError> {
        SignalMap::parse(EMBEDDED_MAP, EMBEDDED_MAP_NAME, net)
    }

    /// Where input `i` is; `None` only for optional inputs the map leaves out.
    pub fn input(&self, i: Input) -> Option<Binding> {
        self.inputs[i.index()]
    }

    /// Where output `o` goes.
    pub fn output(&self, o: Output) -> Binding {
        self.outputs[o.index()]
    }
}

fn bind(
    file: &str,
    section: &'static str,
    key: &str,
    e: &Entry,
    quantity: Quantity,
    net: &Network,
) -> Result<Binding, MapError> {
    let message = net.message_by_name(&e.message).ok_or_else(|| {
        binding_error(
            file,
            section,
            key,
            format!("message {} is not in {}", e.message, net.source),
        )
    })?;
    let msg = &net.messages[message];
    let signal = msg.signal_index(&e.signal).ok_or_else(|| {
        binding_error(
            file,
            section,
            key,
            format!(
                "message {} has no signal {} in {}",
                e.message, e.signal, net.source
            ),
        )
    })?;
    let unit = &msg.signals[signal].unit;
    let scale_err = |detail: String| {
        binding_error(
            file,
            section,
            key,
            format!("message {} signal {}: {detail}", e.message, e.signal),
        )
    };
    let scale = match e.scale {
        Some(s) if s.is_finite() && s != 0.0 => s,
        Some(s) => return Err(scale_err(format!("scale {s} must be finite and non-zero"))),
        None => quantity.scale_of(unit).ok_or_else(|| {
            scale_err(format!(
                "DBC unit \"{unit}\" is not a unit of {quantity:?}; give `scale`"
            ))
        })?,
    };
    Ok(Binding {
        message,
        signal,
        scale,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_map_binds_everything() {
        let net = Network::embedded();
        let map = SignalMap::embedded(&net).unwrap();
        for &i in Input::ALL {
            assert!(map.input(i).is_some(), "{}", i.name());
        }
        let b = map.input(Input::SteerWheelAngle).unwrap();
        assert_eq!(net.messages[b.message].name, "STEERING");
        assert!((b.to_si(180.0) - std::f64::consts::PI).abs() < 1e-12);
        let y = map.input(Input::YawRate).unwrap();
        assert!((y.scale - std::f64::consts::PI / 180.0).abs() < 1e-15);
        let t = map.output(Output::TorqueRequestRr);
        assert_eq!(net.messages[t.message].name, "MOTOR_TORQUE_REQ_RR");
        assert_eq!(t.scale, 1.0);
        let r = map.output(Output::StatusYawRateRef);
        assert!((r.from_si(1.0) - 57.29577951308232).abs() < 1e-9);
    }

    #[test]
    fn errors_name_file_key_message_and_signal() {
        let net = Network::embedded();
        let good = EMBEDDED_MAP;
        let bad = good.replace("signal = \"WHEEL_SPEED_RL\"", "signal = \"WHEEL_SPEED_XX\"");
        let e = SignalMap::parse(&bad, "my.map.toml", &net)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("my.map.toml") && e.contains("wheel_speed_rl") && e.contains("WHEEL_SPEEDS"),
            "{e}"
        );
        assert!(e.contains("WHEEL_SPEED_XX"), "{e}");
        let bad = good.replace("message = \"IMU\"", "message = \"IMU2\"");
        let e = SignalMap::parse(&bad, "m.toml", &net)
            .unwrap_err()
            .to_string();
        assert!(e.contains("IMU2") && e.contains("m.toml"), "{e}");
        let bad = format!("{good}\n[inputs.bogus]\nmessage = \"IMU\"\nsignal = \"YAW_RATE\"\n");
        assert!(SignalMap::parse(&bad, "m.toml", &net).is_err());
    }

    #[test]
    fn missing_required_and_unit_mismatch() {
        let net = Network::embedded();
        let e = SignalMap::parse("[inputs]\n", "m.toml", &net).unwrap_err();
        assert!(e.to_string().contains("missing"), "{e}");
        // A torque bound to an angle signal without a scale: the unit does not fit.
        let bad = EMBEDDED_MAP.replace(
            "driver_torque = { message = \"DRIVER_DEMAND\", signal = \"DRIVER_TORQUE_REQ\" }",
            "driver_torque = { message = \"STEERING\", signal = \"STEER_WHEEL_ANGLE\" }",
        );
        assert_ne!(bad, EMBEDDED_MAP);
        let e = SignalMap::parse(&bad, "m.toml", &net)
            .unwrap_err()
            .to_string();
        assert!(e.contains("deg") && e.contains("driver_torque"), "{e}");
    }
}
