//! The map's `[buses]` table: which buses the vehicle's network spans, each bus's DBC, its
//! default interface, and whether tvgw may send on it.
//!
//! ```toml
//! [buses.chassis]
//! dbc = "chassis.dbc"        # relative to the map file
//! iface = "can0"             # the default; `--bus chassis=IFACE` overrides it
//! access = "read"            # tvgw never sends here
//!
//! [buses.powertrain]
//! dbc = "powertrain.dbc"
//! iface = "can1"
//! access = "read-write"
//! ```
//!
//! Only text is read here (the table's entries, checked); the DBC files are read at the edge
//! (`crate::config`), which joins them into one network ([`crate::can::bus`]) before the rest
//! of the map is bound to it. Every error names the file and the key.

use std::collections::BTreeMap;

use serde::Deserialize;

use super::bus::{valid_bus_name, Access, MAX_BUSES};
use super::map::MapError;

/// One `[buses.NAME]` table as written.
#[derive(Clone, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(deny_unknown_fields)]
pub(crate) struct BusEntry {
    dbc: Option<String>,
    iface: Option<String>,
    access: Option<String>,
}

/// One bus the map declares.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct BusDecl {
    /// The bus's name (`[buses.NAME]`).
    pub name: String,
    /// Its DBC file as written (relative to the map file's directory unless absolute); `None`:
    /// `--dbc`, or the embedded network.
    pub dbc: Option<String>,
    /// Its default CAN interface.
    pub iface: Option<String>,
    /// Whether tvgw may send on it; `None`: only where the map's outputs are.
    pub access: Option<Access>,
}

/// Only the `[buses]` table of a map file (the rest is bound later, against the network).
#[derive(Deserialize)]
struct BusesOnly {
    #[serde(default)]
    buses: BTreeMap<String, BusEntry>,
}

fn err(file: &str, key: String, detail: impl Into<String>) -> MapError {
    MapError::Binding {
        file: file.to_string(),
        section: "buses",
        key,
        detail: detail.into(),
    }
}

/// The buses a map file declares, in name order; empty when it has no `[buses]` table.
/// `source` names the file in errors.
pub fn declared(toml_text: &str, source: &str) -> Result<Vec<BusDecl>, MapError> {
    let file: BusesOnly = toml::from_str(toml_text).map_err(|e| MapError::Syntax {
        file: source.to_string(),
        detail: e.to_string(),
    })?;
    check(&file.buses, source)
}

/// The `[buses]` entries checked: names, interfaces, access.
pub(crate) fn check(
    table: &BTreeMap<String, BusEntry>,
    source: &str,
) -> Result<Vec<BusDecl>, MapError> {
    if table.len() > MAX_BUSES {
        return Err(err(
            source,
            String::new(),
            format!("{} buses: at most {MAX_BUSES}", table.len()),
        ));
    }
    let mut out = Vec::with_capacity(table.len());
    for (name, e) in table {
        valid_bus_name(name).map_err(|d| err(source, name.clone(), format!("bus name {d}")))?;
        let access = match e.access.as_deref() {
            None => None,
            Some(a) => Some(Access::from_name(a).ok_or_else(|| {
                err(
                    source,
                    format!("{name}.access"),
                    format!("\"{a}\": use \"read\" (tvgw never sends on it) or \"read-write\""),
                )
            })?),
        };
        if let Some(i) = &e.iface {
            valid_iface(i).map_err(|d| err(source, format!("{name}.iface"), d))?;
        }
        if e.dbc.as_deref().is_some_and(|d| d.trim().is_empty()) {
            return Err(err(source, format!("{name}.dbc"), "is empty"));
        }
        out.push(BusDecl {
            name: name.clone(),
            dbc: e.dbc.clone(),
            iface: e.iface.clone(),
            access,
        });
    }
    Ok(out)
}

/// Whether `iface` can name a network interface: 1 to 15 bytes, no '/', ':', '=' or white
/// space (Linux's IFNAMSIZ less the terminator).
pub fn valid_iface(iface: &str) -> Result<(), String> {
    if iface.is_empty() || iface.len() > 15 {
        return Err(format!(
            "interface \"{iface}\": a Linux interface name has 1 to 15 characters"
        ));
    }
    if iface
        .chars()
        .any(|c| c == '/' || c == ':' || c == '=' || c.is_whitespace())
    {
        return Err(format!(
            "interface \"{iface}\" may not hold '/', ':', '=' or white space"
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn buses_are_read_with_their_dbc_interface_and_access() {
        let text = r#"
[buses.powertrain]
dbc = "pt.dbc"
iface = "can1"
access = "read-write"

[buses.chassis]
dbc = "chassis.dbc"
access = "read"
"#;
        let b = declared(text, "m.toml").unwrap();
        assert_eq!(b.len(), 2);
        assert_eq!(b[0].name, "chassis");
        assert_eq!(b[0].access, Some(Access::Read));
        assert_eq!(b[0].iface, None);
        assert_eq!(b[1].dbc.as_deref(), Some("pt.dbc"));
        assert_eq!(b[1].iface.as_deref(), Some("can1"));
        assert!(declared("[inputs]\n", "m.toml").unwrap().is_empty());
    }

    #[test]
    fn every_error_names_the_file_and_the_key() {
        let e = |text: &str| declared(text, "m.toml").unwrap_err().to_string();
        let s = e("[buses.chassis]\naccess = \"ro\"\n");
        assert!(
            s.contains("m.toml") && s.contains("chassis.access") && s.contains("\"ro\""),
            "{s}"
        );
        let s = e("[buses.chassis]\niface = \"can0 can1\"\n");
        assert!(
            s.contains("chassis.iface") && s.contains("white space"),
            "{s}"
        );
        let s = e("[buses.chassis]\nspeed = 500000\n");
        assert!(s.contains("m.toml") && s.contains("speed"), "{s}");
        let s = e("[buses.\"a.b\"]\n");
        assert!(s.contains("[buses] a.b") && s.contains("letters"), "{s}");
        let s = e("[buses.x]\ndbc = \" \"\n");
        assert!(s.contains("x.dbc") && s.contains("empty"), "{s}");
    }
}
