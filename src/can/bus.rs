//! The CAN buses of a vehicle network: a gateway between a chassis bus and a powertrain bus
//! reads sensors on one and sends torque requests on the other, each bus with its own DBC.
//!
//! [`Network::join`] makes one network of several compiled DBCs, one per bus: the messages of
//! every bus in one list (so a message is still one index for the map, the gateway and the
//! simulated vehicle), each message tagged with its [`Bus`], identifiers looked up per bus
//! ([`Network::message_on`]: two buses may use one identifier for different messages). A
//! message name is `NAME` when only one bus has it, else `BUS.NAME` ([`Network::message_named`];
//! DBC names are C identifiers, so the dot cannot be part of one).
//!
//! Each bus says whether tvgw may transmit on it ([`Access`]): the map binds tvgw's outputs only
//! to messages of a `ReadWrite` bus, the gateway refuses anything else at construction and never
//! puts a frame for a `Read` bus into its transmit buffer, and the daemon opens no transmit path
//! to one.
//!
//! A network compiled from one DBC ([`Network::parse`]) has one bus, [`MAIN_BUS_NAME`],
//! read-write.

use std::collections::HashSet;

use super::dbc::{Message, Network};

/// A bus of the network, by index into [`Network::buses`]: frames in say which bus they came
/// from, frames out which bus they go to.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Bus(pub u8);

impl Bus {
    /// The first bus (the only one of a network compiled from one DBC).
    pub const MAIN: Bus = Bus(0);

    /// Its index into [`Network::buses`].
    pub fn index(self) -> usize {
        usize::from(self.0)
    }
}

/// The most buses one network may span.
pub const MAX_BUSES: usize = 8;

/// The name of the one bus of a network compiled from one DBC.
pub const MAIN_BUS_NAME: &str = "main";

/// Whether tvgw may transmit on a bus.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Access {
    /// tvgw only listens: no frame is ever sent on it.
    Read,
    /// tvgw listens and sends its outputs.
    #[default]
    ReadWrite,
}

impl Access {
    /// The map's spelling (`access = "read"` / `"read-write"`).
    pub fn name(self) -> &'static str {
        match self {
            Access::Read => "read",
            Access::ReadWrite => "read-write",
        }
    }

    /// From the map's spelling.
    pub fn from_name(s: &str) -> Option<Access> {
        match s {
            "read" | "read-only" => Some(Access::Read),
            "read-write" => Some(Access::ReadWrite),
            _ => None,
        }
    }
}

/// One bus of a network.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct BusInfo {
    /// Its name (`chassis`, `powertrain`; [`MAIN_BUS_NAME`] for a one-DBC network).
    pub name: String,
    /// The DBC its messages were compiled from (a file name, for messages).
    pub source: String,
    /// Whether tvgw may send on it.
    pub access: Access,
    /// The CAN interface it is reached on by default (the map's `iface`), if one is named.
    pub iface: Option<String>,
}

impl BusInfo {
    /// A bus named `name`, compiled from `source`, with `access`, no default interface.
    pub fn new(name: &str, source: &str, access: Access) -> BusInfo {
        BusInfo {
            name: name.to_string(),
            source: source.to_string(),
            access,
            iface: None,
        }
    }
}

/// Where a network of `buses` came from, for messages: the one DBC, or each bus's.
pub(crate) fn joined_source(buses: &[BusInfo]) -> String {
    match buses {
        [one] => one.source.clone(),
        several => several
            .iter()
            .map(|b| format!("{} (bus {})", b.source, b.name))
            .collect::<Vec<_>>()
            .join(", "),
    }
}

/// Why several networks cannot be joined.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum JoinError {
    /// A bus name that is empty, not `[A-Za-z0-9_-]`, or taken.
    #[error("bus name \"{name}\": {detail}")]
    BusName { name: String, detail: &'static str },
    /// More buses than [`MAX_BUSES`], or none.
    #[error("{count} buses: a network has 1 to {MAX_BUSES}")]
    Count { count: usize },
    /// More messages than one network holds.
    #[error("{count} messages over all buses: at most 65534 are supported")]
    Messages { count: usize },
}

/// Why a message name does not name one message.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum NameError {
    /// No message of that name (on that bus).
    #[error("message {name} is not in {within}")]
    NotFound { name: String, within: String },
    /// The DBC has it, but the lenient load left it out ([`crate::can::dbc::SkippedMessage`]).
    #[error("message {name} cannot be used: {reason}")]
    Skipped { name: String, reason: String },
    /// Several buses have it: it must be written `BUS.NAME`.
    #[error("message {name} is on buses {}: write it as {}", buses.join(", "), buses.iter().map(|b| format!("{b}.{name}")).collect::<Vec<_>>().join(" or "))]
    Ambiguous { name: String, buses: Vec<String> },
}

/// Whether `name` may name a bus: 1 to 32 characters of `[A-Za-z0-9_-]`.
pub fn valid_bus_name(name: &str) -> Result<(), &'static str> {
    if name.is_empty() || name.len() > 32 {
        return Err("must have 1 to 32 characters");
    }
    if !name
        .bytes()
        .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
    {
        return Err("may hold only letters, digits, '_' and '-'");
    }
    Ok(())
}

impl Network {
    /// One network of `parts`, one bus each, in order (bus `k` is `parts[k]`): every message
    /// of every part, tagged with its bus. Each part must be a one-bus network (as
    /// [`Network::parse`] makes); its bus name, DBC and access come from its [`BusInfo`].
    pub fn join(parts: Vec<(BusInfo, Network)>) -> Result<Network, JoinError> {
        if parts.is_empty() || parts.len() > MAX_BUSES {
            return Err(JoinError::Count { count: parts.len() });
        }
        let mut seen = HashSet::new();
        let mut buses = Vec::with_capacity(parts.len());
        let mut messages: Vec<Message> = Vec::new();
        let mut nodes: Vec<String> = Vec::new();
        let mut skipped = Vec::new();
        for (k, (info, net)) in parts.into_iter().enumerate() {
            valid_bus_name(&info.name).map_err(|detail| JoinError::BusName {
                name: info.name.clone(),
                detail,
            })?;
            if !seen.insert(info.name.clone()) {
                return Err(JoinError::BusName {
                    name: info.name,
                    detail: "is used by another bus",
                });
            }
            for mut m in net.messages {
                m.bus = Bus(k as u8);
                messages.push(m);
            }
            for mut s in net.skipped {
                s.bus = Bus(k as u8);
                skipped.push(s);
            }
            for n in net.nodes {
                if !nodes.contains(&n) {
                    nodes.push(n);
                }
            }
            buses.push(info);
        }
        if messages.len() >= usize::from(u16::MAX) {
            return Err(JoinError::Messages {
                count: messages.len(),
            });
        }
        let mut net = Network::from_buses(messages, nodes, buses);
        net.skipped = skipped;
        Ok(net)
    }

    /// The bus called `name`.
    pub fn bus_by_name(&self, name: &str) -> Option<Bus> {
        self.buses
            .iter()
            .position(|b| b.name == name)
            .map(|k| Bus(k as u8))
    }

    /// The bus `bus`, when the network has it.
    pub fn bus(&self, bus: Bus) -> Option<&BusInfo> {
        self.buses.get(bus.index())
    }

    /// Whether tvgw may send on `bus` (false for a bus the network does not have).
    pub fn writable(&self, bus: Bus) -> bool {
        self.bus(bus).is_some_and(|b| b.access == Access::ReadWrite)
    }

    /// The names of the CAN FD messages of `bus` (its socket must carry CAN FD frames).
    pub fn fd_messages(&self, bus: Bus) -> impl Iterator<Item = &str> {
        self.messages
            .iter()
            .filter(move |m| m.bus == bus && m.fd)
            .map(|m| m.name.as_str())
    }

    /// Set the access of `bus` (where the map leaves it to the outputs: see `crate::config`).
    pub fn set_access(&mut self, bus: Bus, access: Access) {
        if let Some(b) = self.buses.get_mut(bus.index()) {
            b.access = access;
        }
    }

    /// The message that `name` names: `NAME` when one bus has a message of that name,
    /// `BUS.NAME` for the one on bus `BUS`.
    pub fn message_named(&self, name: &str) -> Result<usize, NameError> {
        if let Some((bus, plain)) = name.split_once('.') {
            if let Some(b) = self.bus_by_name(bus) {
                return self
                    .messages_called(plain)
                    .find(|&m| self.messages[m].bus == b)
                    .ok_or_else(|| {
                        self.skipped_error(plain, Some(b))
                            .unwrap_or_else(|| NameError::NotFound {
                                name: plain.to_string(),
                                within: format!("bus {bus} ({})", self.buses[b.index()].source),
                            })
                    });
            }
        }
        let all: Vec<usize> = self.messages_called(name).collect();
        match all.as_slice() {
            [m] => Ok(*m),
            [] => Err(self
                .skipped_error(name, None)
                .unwrap_or_else(|| NameError::NotFound {
                    name: name.to_string(),
                    within: self.source.clone(),
                })),
            several => Err(NameError::Ambiguous {
                name: name.to_string(),
                buses: several
                    .iter()
                    .map(|&m| self.buses[self.messages[m].bus.index()].name.clone())
                    .collect(),
            }),
        }
    }

    /// Why `name` (on `bus`, or on any) is not a message, when the lenient load skipped it.
    fn skipped_error(&self, name: &str, bus: Option<Bus>) -> Option<NameError> {
        self.skipped
            .iter()
            .find(|s| s.name == name && bus.map_or(true, |b| s.bus == b))
            .map(|s| NameError::Skipped {
                name: name.to_string(),
                reason: s.reason.clone(),
            })
    }

    /// The name that [`Network::message_named`] reads back as message `m`: its own name, or
    /// `BUS.NAME` when another bus has a message of that name too.
    pub fn qualified_name(&self, m: usize) -> String {
        let msg = &self.messages[m];
        if self.messages_called(&msg.name).count() > 1 {
            format!("{}.{}", self.buses[msg.bus.index()].name, msg.name)
        } else {
            msg.name.clone()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const CHASSIS: &str = r#"
VERSION ""
BU_: ABS TVGW
BO_ 256 WHEELS: 8 ABS
 SG_ SPEED : 0|16@1+ (0.01,0) [0|655.35] "km/h" TVGW
BO_ 512 SHARED: 8 ABS
 SG_ A : 0|8@1+ (1,0) [0|255] "" TVGW
"#;
    const POWERTRAIN: &str = r#"
VERSION ""
BU_: TVGW INV
BO_ 256 TORQUE: 8 TVGW
 SG_ T : 0|16@1- (0.1,0) [-3000|3000] "Nm" INV
BO_ 513 SHARED: 8 INV
 SG_ B : 0|8@1+ (1,0) [0|255] "" TVGW
"#;

    fn two() -> Network {
        let c = Network::parse(CHASSIS, "chassis.dbc").unwrap();
        let p = Network::parse(POWERTRAIN, "powertrain.dbc").unwrap();
        Network::join(vec![
            (BusInfo::new("chassis", "chassis.dbc", Access::Read), c),
            (
                BusInfo::new("powertrain", "powertrain.dbc", Access::ReadWrite),
                p,
            ),
        ])
        .unwrap()
    }

    #[test]
    fn one_identifier_on_two_buses_is_two_messages() {
        let net = two();
        let wheels = net.message_on(Bus(0), 256, false).unwrap();
        let torque = net.message_on(Bus(1), 256, false).unwrap();
        assert_eq!(net.messages[wheels].name, "WHEELS");
        assert_eq!(net.messages[torque].name, "TORQUE");
        assert_eq!(net.messages[torque].bus, Bus(1));
        assert_eq!(net.message_on(Bus(2), 256, false), None);
        assert_eq!(net.message_on(Bus(1), 512, false), None);
        assert!(!net.writable(Bus(0)) && net.writable(Bus(1)) && !net.writable(Bus(5)));
        assert_eq!(net.bus_by_name("powertrain"), Some(Bus(1)));
        assert_eq!(net.nodes, ["ABS", "TVGW", "INV"]);
    }

    #[test]
    fn a_name_on_two_buses_must_be_qualified() {
        let net = two();
        assert_eq!(net.message_named("WHEELS").unwrap(), 0);
        let e = net.message_named("SHARED").unwrap_err().to_string();
        assert!(
            e.contains("chassis, powertrain") && e.contains("chassis.SHARED or powertrain.SHARED"),
            "{e}"
        );
        let p = net.message_named("powertrain.SHARED").unwrap();
        assert_eq!(net.messages[p].signals[0].name, "B");
        assert_eq!(net.qualified_name(p), "powertrain.SHARED");
        assert_eq!(net.qualified_name(0), "WHEELS");
        let e = net.message_named("chassis.TORQUE").unwrap_err().to_string();
        assert!(e.contains("bus chassis (chassis.dbc)"), "{e}");
        assert!(net.message_named("NOPE").is_err());
        assert_eq!(net.message_by_name("SHARED"), None);
        assert_eq!(net.message_by_name("chassis.SHARED"), Some(1));
    }

    #[test]
    fn bus_names_are_checked() {
        let c = || Network::parse(CHASSIS, "c.dbc").unwrap();
        let bad = |name: &str| {
            Network::join(vec![(BusInfo::new(name, "c.dbc", Access::Read), c())])
                .unwrap_err()
                .to_string()
        };
        assert!(bad("").contains("1 to 32"));
        assert!(bad("a.b").contains("letters"));
        let e = Network::join(vec![
            (BusInfo::new("x", "c.dbc", Access::Read), c()),
            (BusInfo::new("x", "c.dbc", Access::Read), c()),
        ])
        .unwrap_err();
        assert!(e.to_string().contains("another bus"), "{e}");
        assert!(Network::join(vec![]).is_err());
    }

    #[test]
    fn one_dbc_is_one_read_write_bus() {
        let net = Network::embedded();
        assert_eq!(net.buses.len(), 1);
        assert_eq!(net.buses[0].name, MAIN_BUS_NAME);
        assert!(net.writable(Bus::MAIN));
        assert!(net.messages.iter().all(|m| m.bus == Bus::MAIN));
    }
}
