//! The controller's logical inputs and outputs bound to DBC signals (`dbc/tvgw.map.toml`),
//! and what the map declares per message.
//!
//! A binding names a message and a signal and how a DBC value becomes SI:
//! `si = dbc_value * scale`. `scale` may be written in the map; when it is not, it follows from
//! the DBC signal's unit ([`crate::can::units`]: case-insensitive; a wheel speed in km/h, mph
//! or m/s through the vehicle's rolling radius), and a unit that does not fit the logical
//! signal's quantity, an unknown unit, or no unit on a physical quantity is an error. An input
//! may name qualifier signals of its message (`valid_if`): a sensor that reports itself
//! invalid counts as a stale input. `[messages.NAME]` declares a message's E2E scheme
//! ([`crate::can::map_messages`]); a message the map uses without declaring one gets tvgw's own.
//! Loading a map against a network checks every entry, so the same binary serves another
//! vehicle's DBC by changing only the map; every error names the file, the key and what is
//! wrong.

use std::collections::BTreeMap;

use serde::Deserialize;

use super::bus::Access;
use super::dbc::{Message, Network};
use super::e2e::Scheme;
use super::map_buses::{self, BusEntry};
use super::map_messages::{self, MessageEntry};
use super::qualifier::RawValues;
pub use super::qualifier::{Qualifier, MAX_QUALIFIERS};
pub use super::units::Quantity;
use super::units::UnitError;

/// The map compiled into tvgw.
pub const EMBEDDED_MAP: &str = include_str!("../../dbc/tvgw.map.toml");
/// Name under which the embedded map reports errors.
pub const EMBEDDED_MAP_NAME: &str = "dbc/tvgw.map.toml (embedded)";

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
    /// The input's bit in a set of inputs (`1 << index`; fewer than 32 inputs).
    pub fn bit(self) -> u32 {
        1 << self.index()
    }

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

// A set of inputs is a `u32` of their bits.
const _: () = assert!(Input::ALL.len() <= 32);

logical! {
    /// A logical input of the controller. SI units after scaling, ISO 8855 signs.
    Input {
        /// [rad/s] wheel speed front left
        WheelSpeedFl = ("wheel_speed_fl", WheelSpeed, false),
        /// [rad/s] wheel speed front right
        WheelSpeedFr = ("wheel_speed_fr", WheelSpeed, false),
        /// [rad/s] wheel speed rear left
        WheelSpeedRl = ("wheel_speed_rl", WheelSpeed, false),
        /// [rad/s] wheel speed rear right
        WheelSpeedRr = ("wheel_speed_rr", WheelSpeed, false),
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

/// Whether message `m` can carry a bound signal on its bus: a DBC loaded leniently keeps a
/// classic message longer than 8 bytes (no classic bus carries it) and skips a second
/// message with an identifier or a name already taken (its frames, or the map's name, could
/// be either).
fn usable(net: &Network, m: usize) -> Result<(), String> {
    let msg = &net.messages[m];
    if !msg.fd && msg.len > 8 {
        return Err(format!(
            "message {} has {} bytes: a classic CAN frame carries at most 8 (a CAN FD message says so with VFrameFormat)",
            msg.name, msg.len
        ));
    }
    for s in net.skipped.iter().filter(|s| s.bus == msg.bus) {
        if s.id == msg.id && s.extended == msg.extended {
            return Err(format!(
                "message {} has identifier 0x{:X}, and so has the DBC's message {}: a frame of it could be either",
                msg.name, msg.id, s.name
            ));
        }
        if s.name == msg.name {
            return Err(format!(
                "the DBC has two messages called {} (0x{:X} and 0x{:X}): the map's name could be either",
                msg.name, msg.id, s.id
            ));
        }
    }
    Ok(())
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
    #[serde(default)]
    messages: BTreeMap<String, MessageEntry>,
    /// Read by `crate::config` before the map is bound (`map_buses::declared`); checked here
    /// too, so that a bad entry is an error whoever reads the file.
    #[serde(default)]
    buses: BTreeMap<String, BusEntry>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Entry {
    message: String,
    signal: String,
    scale: Option<f64>,
    /// Qualifier signals of the same message and the raw values that mean "valid".
    valid_if: Option<BTreeMap<String, RawValues>>,
}

/// Every logical signal bound to the network it was loaded against, each used message's E2E
/// scheme, the inputs' qualifiers.
#[derive(Clone, Debug, PartialEq)]
pub struct SignalMap {
    inputs: Vec<Option<Binding>>,
    outputs: Vec<Binding>,
    qualifiers: Vec<Option<Qualifier>>,
    /// E2E scheme by message index: every message the map uses has one.
    schemes: Vec<Option<Scheme>>,
}

impl SignalMap {
    /// Parse a map and check every entry against `net`; `source` names the file in errors.
    /// A wheel speed in a linear unit is an error here (it needs the rolling radius: see
    /// [`SignalMap::parse_for_vehicle`]).
    pub fn parse(toml_text: &str, source: &str, net: &Network) -> Result<SignalMap, MapError> {
        Self::parse_with(toml_text, source, net, None)
    }

    /// [`SignalMap::parse`] for a vehicle whose wheels roll on `wheel_radius_m` [m]: wheel
    /// speeds in km/h, mph or m/s become rad/s through it.
    pub fn parse_for_vehicle(
        toml_text: &str,
        source: &str,
        net: &Network,
        wheel_radius_m: f64,
    ) -> Result<SignalMap, MapError> {
        Self::parse_with(toml_text, source, net, Some(wheel_radius_m))
    }

    fn parse_with(
        toml_text: &str,
        source: &str,
        net: &Network,
        wheel_radius_m: Option<f64>,
    ) -> Result<SignalMap, MapError> {
        let file: MapFile = toml::from_str(toml_text).map_err(|e| MapError::Syntax {
            file: source.to_string(),
            detail: e.to_string(),
        })?;
        map_buses::check(&file.buses, source)?;
        let ctx = BindCtx {
            file: source,
            net,
            wheel_radius_m,
        };
        let (inputs, qualifiers) = ctx.inputs(&file.inputs)?;
        let outputs = ctx.outputs(&file.outputs)?;
        let mut schemes = map_messages::declared(source, &file.messages, net)?;
        let used = Input::ALL
            .iter()
            .filter_map(|&i| inputs[i.index()].map(|b| ("inputs", i.name(), b)))
            .chain(
                Output::ALL
                    .iter()
                    .map(|&o| ("outputs", o.name(), outputs[o.index()])),
            );
        for (section, key, b) in used {
            if schemes[b.message].is_none() {
                schemes[b.message] = Some(ctx.default_scheme(section, key, b.message)?);
            }
        }
        Ok(SignalMap {
            inputs,
            outputs,
            qualifiers,
            schemes,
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

    /// Input `i`'s qualifiers, if the map gives it any.
    pub fn qualifier(&self, i: Input) -> Option<&Qualifier> {
        self.qualifiers[i.index()].as_ref()
    }

    /// The E2E scheme of message `message` (an index into the network's messages): `Some`
    /// for every message the map uses, and for those it declares.
    pub fn e2e(&self, message: usize) -> Option<&Scheme> {
        self.schemes.get(message).and_then(Option::as_ref)
    }
}

/// What binding one entry needs.
struct BindCtx<'a> {
    file: &'a str,
    net: &'a Network,
    wheel_radius_m: Option<f64>,
}

/// The inputs (with their qualifiers) of a map file, by `Input::index`.
type BoundInputs = (Vec<Option<Binding>>, Vec<Option<Qualifier>>);

impl BindCtx<'_> {
    fn missing(&self, section: &'static str, key: &str) -> MapError {
        binding_error(self.file, section, key, "missing (required)".to_string())
    }

    /// Every `[inputs]` entry bound; the required ones present, the friction pair together.
    fn inputs(&self, table: &BTreeMap<String, Entry>) -> Result<BoundInputs, MapError> {
        let mut inputs = vec![None; Input::ALL.len()];
        let mut qualifiers = vec![None; Input::ALL.len()];
        for (key, entry) in table {
            let input = Input::from_name(key).ok_or_else(|| {
                binding_error(
                    self.file,
                    "inputs",
                    key,
                    "no such logical input".to_string(),
                )
            })?;
            let b = self.bind("inputs", key, entry, input.quantity())?;
            qualifiers[input.index()] =
                self.qualifier(key, entry, &self.net.messages[b.message])?;
            inputs[input.index()] = Some(b);
        }
        if let Some(i) = Input::ALL
            .iter()
            .find(|i| inputs[i.index()].is_none() && !i.optional())
        {
            return Err(self.missing("inputs", i.name()));
        }
        let (coeff, valid) = (Input::FrictionCoeff, Input::FrictionValid);
        match (inputs[coeff.index()], inputs[valid.index()]) {
            (Some(_), None) => Err(self.missing("inputs", valid.name())),
            (None, Some(_)) => Err(self.missing("inputs", coeff.name())),
            _ => Ok((inputs, qualifiers)),
        }
    }

    /// Every `[outputs]` entry bound, all of them present, by `Output::index`.
    fn outputs(&self, table: &BTreeMap<String, Entry>) -> Result<Vec<Binding>, MapError> {
        let mut outputs = vec![None; Output::ALL.len()];
        for (key, entry) in table {
            let output = Output::from_name(key).ok_or_else(|| {
                binding_error(
                    self.file,
                    "outputs",
                    key,
                    "no such logical output".to_string(),
                )
            })?;
            if entry.valid_if.is_some() {
                return Err(binding_error(
                    self.file,
                    "outputs",
                    key,
                    "`valid_if` qualifies inputs only".to_string(),
                ));
            }
            let b = self.bind("outputs", key, entry, output.quantity())?;
            let bus = self.net.messages[b.message].bus;
            if let Some(info) = self.net.bus(bus).filter(|i| i.access == Access::Read) {
                return Err(binding_error(
                    self.file,
                    "outputs",
                    key,
                    format!(
                        "message {} is on bus {}, which is read only (`[buses.{}] access = \"read\"`): tvgw sends only on a bus it may write",
                        entry.message, info.name, info.name
                    ),
                ));
            }
            outputs[output.index()] = Some(b);
        }
        Output::ALL
            .iter()
            .map(|&o| outputs[o.index()].ok_or_else(|| self.missing("outputs", o.name())))
            .collect()
    }

    /// tvgw's own scheme for message `m`, which the entry `key` uses and the map does not
    /// declare; the error says what to declare.
    fn default_scheme(
        &self,
        section: &'static str,
        key: &str,
        m: usize,
    ) -> Result<Scheme, MapError> {
        let msg = &self.net.messages[m];
        Scheme::tvgw(msg).map_err(|_| {
            binding_error(
                self.file,
                section,
                key,
                format!(
                    "message {0} of {1} has no COUNTER and CHECKSUM of tvgw's own E2E scheme: declare its scheme under [messages.{0}] (`counter`, `checksum`), or `e2e = \"none\"`",
                    msg.name, self.net.source
                ),
            )
        })
    }

    fn bind(
        &self,
        section: &'static str,
        key: &str,
        e: &Entry,
        quantity: Quantity,
    ) -> Result<Binding, MapError> {
        let (file, net) = (self.file, self.net);
        let message = net
            .message_named(&e.message)
            .map_err(|why| binding_error(file, section, key, why.to_string()))?;
        usable(net, message).map_err(|why| binding_error(file, section, key, why))?;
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
            None => quantity
                .scale(unit, self.wheel_radius_m)
                .map_err(|u: UnitError| scale_err(u.to_string()))?,
        };
        Ok(Binding {
            message,
            signal,
            scale,
        })
    }

    /// The qualifiers an input entry names (`valid_if`), checked against its message.
    fn qualifier(
        &self,
        key: &str,
        e: &Entry,
        msg: &Message,
    ) -> Result<Option<Qualifier>, MapError> {
        e.valid_if
            .as_ref()
            .map(|table| Qualifier::new(table, msg))
            .transpose()
            .map_err(|d| binding_error(self.file, "inputs", &format!("{key}.valid_if"), d))
    }
}

#[cfg(test)]
#[path = "map_tests.rs"]
mod tests;
