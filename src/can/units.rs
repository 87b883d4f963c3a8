//! DBC units and how a DBC value becomes SI: the units tvgw recognises (case-insensitively,
//! spaces ignored: `Deg`, `deg/s`, `KM/H`), what each measures, and its SI factor.
//!
//! A wheel speed may come in a linear unit (`km/h`, `mph`, `m/s`): it becomes an angular
//! speed through the rolling radius, `omega = v / r`. A logical signal with a physical
//! quantity and a DBC signal without a unit (`""`) needs an explicit `scale` in the map; so
//! does a unit tvgw does not know.

use std::f64::consts::{PI, TAU};

/// What a logical signal measures; decides which DBC units are acceptable.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Quantity {
    /// [rad/s]
    AngularRate,
    /// [rad/s] a wheel's speed: an angular rate, or a linear speed at the rolling radius.
    WheelSpeed,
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

/// What a DBC unit measures.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    AngularRate,
    LinearSpeed,
    Angle,
    Acceleration,
    Torque,
    Dimensionless,
    Time,
}

impl Kind {
    fn name(self) -> &'static str {
        match self {
            Kind::AngularRate => "an angular rate",
            Kind::LinearSpeed => "a speed",
            Kind::Angle => "an angle",
            Kind::Acceleration => "an acceleration",
            Kind::Torque => "a torque",
            Kind::Dimensionless => "dimensionless",
            Kind::Time => "a time",
        }
    }
}

/// [SI per unit] (kind, name in lower case without spaces, factor). Speeds in m/s, times in
/// microseconds.
const UNITS: &[(Kind, &str, f64)] = &[
    (Kind::AngularRate, "rad/s", 1.0),
    (Kind::AngularRate, "deg/s", PI / 180.0),
    (Kind::AngularRate, "deg/sec", PI / 180.0),
    (Kind::AngularRate, "°/s", PI / 180.0),
    (Kind::AngularRate, "dps", PI / 180.0),
    (Kind::AngularRate, "rpm", TAU / 60.0),
    (Kind::AngularRate, "1/min", TAU / 60.0),
    (Kind::AngularRate, "u/min", TAU / 60.0),
    (Kind::AngularRate, "rev/min", TAU / 60.0),
    (Kind::LinearSpeed, "m/s", 1.0),
    (Kind::LinearSpeed, "km/h", 1.0 / 3.6),
    (Kind::LinearSpeed, "kph", 1.0 / 3.6),
    (Kind::LinearSpeed, "kmh", 1.0 / 3.6),
    (Kind::LinearSpeed, "mph", 0.44704),
    (Kind::Angle, "rad", 1.0),
    (Kind::Angle, "deg", PI / 180.0),
    (Kind::Angle, "degree", PI / 180.0),
    (Kind::Angle, "degrees", PI / 180.0),
    (Kind::Angle, "°", PI / 180.0),
    (Kind::Acceleration, "m/s2", 1.0),
    (Kind::Acceleration, "m/s^2", 1.0),
    (Kind::Acceleration, "m/s²", 1.0),
    (Kind::Acceleration, "m/s/s", 1.0),
    (Kind::Acceleration, "g", 9.80665),
    (Kind::Torque, "nm", 1.0),
    (Kind::Torque, "n.m", 1.0),
    (Kind::Torque, "n*m", 1.0),
    (Kind::Torque, "n·m", 1.0),
    (Kind::Torque, "knm", 1000.0),
    (Kind::Dimensionless, "-", 1.0),
    (Kind::Dimensionless, "1", 1.0),
    (Kind::Dimensionless, "%", 0.01),
    (Kind::Time, "us", 1.0),
    (Kind::Time, "µs", 1.0),
    (Kind::Time, "ms", 1000.0),
];

/// Why a DBC unit gives no scale for a logical signal. The messages say what to do.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum UnitError {
    /// The signal has no unit and the logical signal is a physical quantity.
    #[error("DBC unit is empty: give `scale` (SI = DBC value * scale)")]
    Empty,
    /// tvgw does not know the unit.
    #[error("DBC unit \"{0}\" is not a unit tvgw knows: give `scale` (SI = DBC value * scale)")]
    Unknown(String),
    /// The unit measures something else.
    #[error("DBC unit \"{unit}\" is {is}, not {wanted}: bind another signal or give `scale`")]
    Mismatch {
        unit: String,
        is: &'static str,
        wanted: &'static str,
    },
    /// A linear wheel speed needs the rolling radius, which this load was not given.
    #[error("DBC unit \"{0}\" is a linear speed: it needs the vehicle's rolling radius (load the map with the configuration)")]
    NeedsRadius(String),
}

fn lookup(unit: &str) -> Option<(Kind, f64)> {
    let u: String = unit
        .chars()
        .filter(|c| !c.is_whitespace())
        .flat_map(char::to_lowercase)
        .collect();
    UNITS
        .iter()
        .find(|(_, name, _)| *name == u)
        .map(|&(k, _, f)| (k, f))
}

impl Quantity {
    fn wanted(self) -> &'static str {
        match self {
            Quantity::AngularRate => Kind::AngularRate.name(),
            Quantity::WheelSpeed => "a wheel speed",
            Quantity::Angle => Kind::Angle.name(),
            Quantity::Acceleration => Kind::Acceleration.name(),
            Quantity::Torque => Kind::Torque.name(),
            Quantity::Dimensionless => Kind::Dimensionless.name(),
            Quantity::Microseconds => Kind::Time.name(),
        }
    }

    /// SI value of one DBC `unit` for this quantity; a linear wheel speed divided by
    /// `wheel_radius_m` [m]. The error says why there is none.
    pub fn scale(self, unit: &str, wheel_radius_m: Option<f64>) -> Result<f64, UnitError> {
        let trimmed = unit.trim();
        if trimmed.is_empty() {
            return match self {
                Quantity::Dimensionless => Ok(1.0),
                _ => Err(UnitError::Empty),
            };
        }
        let (kind, factor) =
            lookup(trimmed).ok_or_else(|| UnitError::Unknown(trimmed.to_string()))?;
        let fits = matches!(
            (self, kind),
            (
                Quantity::AngularRate | Quantity::WheelSpeed,
                Kind::AngularRate
            ) | (Quantity::WheelSpeed, Kind::LinearSpeed)
                | (Quantity::Angle, Kind::Angle)
                | (Quantity::Acceleration, Kind::Acceleration)
                | (Quantity::Torque, Kind::Torque)
                | (Quantity::Dimensionless, Kind::Dimensionless)
                | (Quantity::Microseconds, Kind::Time)
        );
        if !fits {
            return Err(UnitError::Mismatch {
                unit: trimmed.to_string(),
                is: kind.name(),
                wanted: self.wanted(),
            });
        }
        if kind == Kind::LinearSpeed {
            return match wheel_radius_m {
                Some(r) if r.is_finite() && r > 0.0 => Ok(factor / r),
                _ => Err(UnitError::NeedsRadius(trimmed.to_string())),
            };
        }
        Ok(factor)
    }

    /// SI value of one DBC `unit`, or `None` when it is not a unit of this quantity (linear
    /// wheel speeds need [`Quantity::scale`] with the rolling radius).
    pub fn scale_of(self, unit: &str) -> Option<f64> {
        self.scale(unit, None).ok()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn units_are_recognised_whatever_their_case() {
        let deg = PI / 180.0;
        for u in ["deg", "Deg", "DEG", " deg ", "°", "degrees"] {
            assert_eq!(Quantity::Angle.scale(u, None), Ok(deg), "{u}");
        }
        for u in ["deg/s", "Deg/s", "DEG/S", "deg / s", "°/s"] {
            assert_eq!(Quantity::AngularRate.scale(u, None), Ok(deg), "{u}");
        }
        assert_eq!(Quantity::Torque.scale("NM", None), Ok(1.0));
        assert_eq!(Quantity::Acceleration.scale("G", None), Ok(9.80665));
        assert_eq!(Quantity::Microseconds.scale("MS", None), Ok(1000.0));
        assert_eq!(Quantity::AngularRate.scale("RPM", None), Ok(TAU / 60.0));
    }

    #[test]
    fn linear_wheel_speeds_go_through_the_rolling_radius() {
        let r = 0.3725;
        let kmh = Quantity::WheelSpeed.scale("km/h", Some(r)).unwrap();
        // 100 km/h on a 0.3725 m wheel: 27.78 m/s, 74.57 rad/s.
        assert!((100.0 * kmh - 100.0 / 3.6 / r).abs() < 1e-12);
        let mph = Quantity::WheelSpeed.scale("MPH", Some(r)).unwrap();
        assert!((60.0 * mph - 60.0 * 1609.344 / 3600.0 / r).abs() < 1e-12);
        assert_eq!(Quantity::WheelSpeed.scale("m/s", Some(0.5)), Ok(2.0));
        assert_eq!(Quantity::WheelSpeed.scale("rad/s", None), Ok(1.0));
        assert!(matches!(
            Quantity::WheelSpeed.scale("km/h", None),
            Err(UnitError::NeedsRadius(_))
        ));
        // A linear speed is not a yaw rate.
        assert!(matches!(
            Quantity::AngularRate.scale("km/h", Some(r)),
            Err(UnitError::Mismatch { .. })
        ));
    }

    #[test]
    fn empty_unknown_and_mismatched_units_say_so() {
        assert_eq!(Quantity::AngularRate.scale("", None), Err(UnitError::Empty));
        assert_eq!(Quantity::Dimensionless.scale("", None), Ok(1.0));
        let e = Quantity::AngularRate
            .scale("furlong/fortnight", None)
            .unwrap_err();
        assert!(e.to_string().contains("\"furlong/fortnight\""), "{e}");
        let e = Quantity::Torque.scale("deg", None).unwrap_err();
        assert!(
            e.to_string().contains("an angle") && e.to_string().contains("a torque"),
            "{e}"
        );
    }
}
