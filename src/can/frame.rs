//! The classic CAN frame that crosses the edge between transport and core.
//!
//! [`CanFrame`] is a plain value (no heap, `Copy`) and implements [`embedded_can::Frame`], so
//! the codec and the gateway work with any transport whose frames convert to it (SocketCAN,
//! candump logs, the simulator).

use embedded_can::{ExtendedId, Id, StandardId};

/// Error-frame flag in a SocketCAN identifier (`CAN_ERR_FLAG`); candump prints error frames
/// with it set.
pub const CAN_ERR_FLAG: u32 = 0x2000_0000;
/// Mask of the error class bits of an error frame's identifier (`CAN_ERR_MASK`).
pub const CAN_ERR_MASK: u32 = 0x1FFF_FFFF;

/// A classic CAN 2.0 frame: data, remote or error frame, up to 8 data bytes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CanFrame {
    /// Identifier (11 or 29 bits). For error frames: the error class bits as an extended id.
    id: Id,
    /// Payload; bytes beyond `len` are 0.
    data: [u8; 8],
    /// [byte] data length code, 0 to 8 (for remote frames: the requested length).
    len: u8,
    /// Remote transmission request.
    remote: bool,
    /// Error frame (the identifier holds the error class, the data the details).
    error: bool,
}

impl Default for CanFrame {
    fn default() -> Self {
        CanFrame {
            id: Id::Standard(StandardId::ZERO),
            data: [0; 8],
            len: 0,
            remote: false,
            error: false,
        }
    }
}

/// The numeric identifier of an `Id`, without format flags.
pub fn raw_id(id: Id) -> u32 {
    match id {
        Id::Standard(s) => u32::from(s.as_raw()),
        Id::Extended(e) => e.as_raw(),
    }
}

/// An `Id` from its number and format; `None` when the number does not fit the format.
pub fn make_id(id: u32, extended: bool) -> Option<Id> {
    if extended {
        ExtendedId::new(id).map(Id::Extended)
    } else {
        u16::try_from(id)
            .ok()
            .and_then(StandardId::new)
            .map(Id::Standard)
    }
}

impl CanFrame {
    /// A data frame; `None` when `data` has more than 8 bytes or `id` does not fit 11
    /// (standard) or 29 (extended) bits.
    pub fn new(id: u32, extended: bool, data: &[u8]) -> Option<CanFrame> {
        if data.len() > 8 {
            return None;
        }
        let mut d = [0u8; 8];
        d[..data.len()].copy_from_slice(data);
        Some(CanFrame {
            id: make_id(id, extended)?,
            data: d,
            len: data.len() as u8,
            remote: false,
            error: false,
        })
    }

    /// A remote frame requesting `dlc` bytes; `None` for a bad id or `dlc > 8`.
    pub fn new_remote(id: u32, extended: bool, dlc: usize) -> Option<CanFrame> {
        if dlc > 8 {
            return None;
        }
        Some(CanFrame {
            id: make_id(id, extended)?,
            data: [0; 8],
            len: dlc as u8,
            remote: true,
            error: false,
        })
    }

    /// An error frame with error class bits `class` (without [`CAN_ERR_FLAG`]) and its detail
    /// bytes; `None` when `class` has bits outside [`CAN_ERR_MASK`] or `data` is over 8 bytes.
    pub fn new_error(class: u32, data: &[u8]) -> Option<CanFrame> {
        if class & !CAN_ERR_MASK != 0 {
            return None;
        }
        let mut f = CanFrame::new(class, true, data)?;
        f.error = true;
        Some(f)
    }

    /// Identifier without flags (for error frames: the error class bits).
    pub fn raw_id(&self) -> u32 {
        raw_id(self.id)
    }

    /// 29-bit identifier.
    pub fn is_extended(&self) -> bool {
        matches!(self.id, Id::Extended(_))
    }

    /// Payload (empty for remote frames).
    pub fn data(&self) -> &[u8] {
        if self.remote {
            &[]
        } else {
            &self.data[..usize::from(self.len)]
        }
    }

    /// [byte] data length code (for remote frames: the requested length).
    pub fn dlc(&self) -> usize {
        usize::from(self.len)
    }

    /// Remote transmission request.
    pub fn is_remote(&self) -> bool {
        self.remote
    }

    /// Error frame reported by the controller or driver.
    pub fn is_error(&self) -> bool {
        self.error
    }

    /// The identifier as an [`embedded_can::Id`].
    pub fn id(&self) -> Id {
        self.id
    }
}

impl embedded_can::Frame for CanFrame {
    fn new(id: impl Into<Id>, data: &[u8]) -> Option<Self> {
        match id.into() {
            Id::Standard(s) => CanFrame::new(u32::from(s.as_raw()), false, data),
            Id::Extended(e) => CanFrame::new(e.as_raw(), true, data),
        }
    }

    fn new_remote(id: impl Into<Id>, dlc: usize) -> Option<Self> {
        match id.into() {
            Id::Standard(s) => CanFrame::new_remote(u32::from(s.as_raw()), false, dlc),
            Id::Extended(e) => CanFrame::new_remote(e.as_raw(), true, dlc),
        }
    }

    fn is_extended(&self) -> bool {
        CanFrame::is_extended(self)
    }

    fn is_remote_frame(&self) -> bool {
        self.remote
    }

    fn id(&self) -> Id {
        self.id
    }

    fn dlc(&self) -> usize {
        usize::from(self.len)
    }

    fn data(&self) -> &[u8] {
        CanFrame::data(self)
    }
}

impl CanFrame {
    /// Convert any [`embedded_can::Frame`] (e.g. a SocketCAN frame). Error frames are not
    /// expressible through that trait; transports that see them build them with
    /// [`CanFrame::new_error`].
    pub fn from_frame<F: embedded_can::Frame>(f: &F) -> Option<CanFrame> {
        let (id, ext) = match f.id() {
            Id::Standard(s) => (u32::from(s.as_raw()), false),
            Id::Extended(e) => (e.as_raw(), true),
        };
        if f.is_remote_frame() {
            CanFrame::new_remote(id, ext, f.dlc())
        } else {
            CanFrame::new(id, ext, f.data())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use embedded_can::Frame as _;

    #[test]
    fn rejects_bad_ids_and_long_data() {
        assert!(CanFrame::new(0x800, false, &[]).is_none());
        assert!(CanFrame::new(0x7FF, false, &[]).is_some());
        assert!(CanFrame::new(0x2000_0000, true, &[]).is_none());
        assert!(CanFrame::new(0x1FFF_FFFF, true, &[1; 8]).is_some());
        assert!(CanFrame::new(1, false, &[0; 9]).is_none());
        assert!(CanFrame::new_remote(1, false, 9).is_none());
        assert!(CanFrame::new_error(CAN_ERR_FLAG, &[]).is_none());
    }

    #[test]
    fn accessors_and_trait_agree() {
        let f = CanFrame::new(0x123, false, &[0xDE, 0xAD]).unwrap();
        assert_eq!(f.raw_id(), 0x123);
        assert_eq!(f.data(), &[0xDE, 0xAD]);
        assert_eq!(embedded_can::Frame::dlc(&f), 2);
        assert!(f.is_standard() && f.is_data_frame() && !f.is_error());
        let r = <CanFrame as embedded_can::Frame>::new_remote(ExtendedId::new(0x1234).unwrap(), 4)
            .unwrap();
        assert!(r.is_remote() && r.is_extended() && r.data().is_empty() && r.dlc() == 4);
        let e = CanFrame::new_error(0x4, &[0, 0x10, 0, 0, 0, 0, 0, 0]).unwrap();
        assert!(e.is_error() && e.raw_id() == 4);
        assert_eq!(CanFrame::from_frame(&f), Some(f));
    }
}
