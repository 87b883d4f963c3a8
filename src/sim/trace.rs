//! The trace CSV (design contract, section 3): one row per logged step, header first, SI
//! units, ISO 8855 axes. `rho2_*` are Eq 6 from the plant's true forces and true capacity.

use std::io::{self, Write};

use super::fixed::{push_fixed, push_uint};

use super::plant::Truth;
use crate::can::map::Output;
use crate::gateway::{CycleReport, OwnFrame};

/// What the gateway last said about itself, as the trace records it: from the cycle's report
/// offline, from its `TVGW_STATUS` frame over a bus.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GatewayStatus {
    /// [rad/s] desired yaw rate r_d (Eq 18), CCW +; NaN when the gateway has none.
    pub yaw_rate_ref_radps: f64,
    /// [Nm] yaw moment demand Gz*, CCW +.
    pub yaw_moment_req_nm: f64,
    /// [-] the gateway's estimate of rho2_max.
    pub rho2_max_est: f64,
    /// `TVGW_STATUS.STATE` (`u8::MAX`: nothing readable yet).
    pub state: u8,
    /// `TVGW_STATUS.FAULTS` bits.
    pub faults: u32,
}

impl GatewayStatus {
    /// Before the gateway said anything.
    pub const UNKNOWN: GatewayStatus = GatewayStatus {
        yaw_rate_ref_radps: f64::NAN,
        yaw_moment_req_nm: f64::NAN,
        rho2_max_est: f64::NAN,
        state: u8::MAX,
        faults: 0,
    };

    /// What a cycle's report says.
    pub fn of(r: &CycleReport) -> GatewayStatus {
        GatewayStatus {
            yaw_rate_ref_radps: r.outputs.yaw_rate_ref_radps,
            yaw_moment_req_nm: r.outputs.yaw_moment_req_nm,
            rho2_max_est: r.outputs.rho2_max_est,
            state: r.state.code(),
            faults: r.faults,
        }
    }

    /// What a decoded `TVGW_STATUS` frame says, when it is E2E valid and carries the state.
    pub fn from_frame(f: &OwnFrame) -> Option<GatewayStatus> {
        if !f.e2e_ok {
            return None;
        }
        let state = f.get(Output::StatusState)?;
        let faults = f.get(Output::StatusFaults).unwrap_or(0.0);
        let get = |o| f.get(o).unwrap_or(f64::NAN);
        Some(GatewayStatus {
            yaw_rate_ref_radps: get(Output::StatusYawRateRef),
            yaw_moment_req_nm: get(Output::StatusYawMomentReq),
            rho2_max_est: get(Output::StatusRho2Max),
            state: if (0.0..=255.0).contains(&state) {
                state as u8
            } else {
                u8::MAX
            },
            faults: if faults.is_finite() && faults >= 0.0 {
                faults as u32
            } else {
                0
            },
        })
    }
}

/// One logged instant.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TraceRow {
    /// [s] time.
    pub t_s: f64,
    /// The plant's true state.
    pub truth: Truth,
    /// [rad/s] the controller's desired yaw rate r_d (Eq 18); NaN when none ran yet.
    pub yaw_rate_ref_radps: f64,
    /// [Nm] the controller's yaw moment demand Gz* (Eq 17, corrected sign).
    pub yaw_moment_req_nm: f64,
    /// [-] the controller's own estimate of rho2_max.
    pub rho2_max_est: f64,
    /// The gateway's state after the cycle (`TVGW_STATUS.STATE`).
    pub state: u8,
    /// The gateway's fault bits (`TVGW_STATUS.FAULTS`).
    pub faults: u32,
    /// [rad] steering-wheel angle the driver holds, left +.
    pub steer_wheel_rad: f64,
    /// [Nm] torque requests the motors received, FL, FR, RL, RR.
    pub torque_request_nm: [f64; 4],
}

/// The header row: the required columns first, then extras.
pub const HEADER: &str = "t_s,x_m,y_m,psi_rad,vx_mps,vy_mps,yaw_rate_radps,yaw_rate_ref_radps,\
beta_rad,ax_mps2,ay_mps2,steer_wheel_deg,torque_fl_nm,torque_fr_nm,torque_rl_nm,torque_rr_nm,\
rho2_fl,rho2_fr,rho2_rl,rho2_rr,rho2_max,torque_req_fl_nm,torque_req_fr_nm,torque_req_rl_nm,\
torque_req_rr_nm,yaw_moment_req_nm,rho2_max_est,fz_fl_n,fz_fr_n,fz_rl_n,fz_rr_n,\
slip_angle_fl_rad,slip_angle_fr_rad,slip_angle_rl_rad,slip_angle_rr_rad,\
kappa_fl,kappa_fr,kappa_rl,kappa_rr,gateway_state,gateway_faults";

/// Write `rows` as CSV with [`HEADER`]. `torque_*_nm` are the torques the motors deliver;
/// `torque_req_*_nm` what was asked of them. Numbers are std's fixed-point text
/// ([`super::fixed`]).
pub fn write_trace<W: Write>(mut w: W, rows: &[TraceRow]) -> io::Result<()> {
    writeln!(w, "{HEADER}")?;
    let mut line: Vec<u8> = Vec::with_capacity(512);
    for r in rows {
        line.clear();
        let t = &r.truth;
        let mut put = |x: f64, d: usize| {
            if !line.is_empty() {
                line.push(b',');
            }
            push_fixed(&mut line, x, d);
        };
        for (x, d) in [
            (r.t_s, 4),
            (t.x_m, 4),
            (t.y_m, 4),
            (t.psi_rad, 6),
            (t.u_mps, 4),
            (t.v_mps, 4),
            (t.r_radps, 6),
            (r.yaw_rate_ref_radps, 6),
            (t.beta_rad, 6),
            (t.ax_mps2, 4),
            (t.ay_mps2, 4),
            (r.steer_wheel_rad.to_degrees(), 3),
        ] {
            put(x, d);
        }
        for v in t.motor_torque_nm {
            put(v, 2);
        }
        for v in t.rho2 {
            put(v, 5);
        }
        put(t.rho2_max(), 5);
        for v in r.torque_request_nm {
            put(v, 2);
        }
        put(r.yaw_moment_req_nm, 1);
        put(r.rho2_max_est, 5);
        for v in t.fz_n {
            put(v, 1);
        }
        for v in t.slip_angle_rad {
            put(v, 6);
        }
        for v in t.kappa {
            put(v, 6);
        }
        line.push(b',');
        push_uint(&mut line, r.state.into());
        line.push(b',');
        push_uint(&mut line, r.faults.into());
        line.push(b'\n');
        w.write_all(&line)?;
    }
    w.flush()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_has_the_required_columns_and_rows_match_it() {
        let required = "t_s, x_m, y_m, psi_rad, vx_mps, vy_mps, yaw_rate_radps, \
            yaw_rate_ref_radps, beta_rad, ax_mps2, ay_mps2, steer_wheel_deg, torque_fl_nm, \
            torque_fr_nm, torque_rl_nm, torque_rr_nm, rho2_fl, rho2_fr, rho2_rl, rho2_rr, rho2_max";
        let cols: Vec<&str> = HEADER.split(',').collect();
        for c in required.split(',').map(str::trim) {
            assert!(cols.contains(&c), "missing {c}");
        }
        let mut buf = Vec::new();
        let row = TraceRow {
            t_s: 0.005,
            steer_wheel_rad: 1f64.to_radians(),
            ..TraceRow::default()
        };
        write_trace(&mut buf, &[row, row]).unwrap();
        let text = String::from_utf8(buf).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 3);
        assert_eq!(lines[1].split(',').count(), cols.len());
        assert!(lines[1].starts_with("0.0050,"));
        assert_eq!(lines[1].split(',').nth(11), Some("1.000"));
    }
}
