//! The CAN frame that crosses the edge between transport and core: classic CAN 2.0 or CAN FD.
//!
//! [`CanFrame`] is a plain value (no heap, `Copy`) and implements [`embedded_can::Frame`], so
//! the codec and the gateway work with any transport whose frames convert to it (SocketCAN,
//! candump logs, the simulator). It holds up to 64 data bytes inline, so an FD frame costs no
//! allocation either; a classic frame is built, compared and printed exactly as before (the
//! `embedded_can` constructors build classic frames only).

use embedded_can::{ExtendedId, Id, StandardId};

/// Error-frame flag in a SocketCAN identifier (`CAN_ERR_FLAG`); candump prints error frames
/// with it set.
pub const CAN_ERR_FLAG: u32 = 0x2000_0000;
/// Mask of the error class bits of an error frame's identifier (`CAN_ERR_MASK`).
pub const CAN_ERR_MASK: u32 = 0x1FFF_FFFF;

/// [byte] the most data a CAN FD frame carries.
pub const CANFD_MAX_LEN: usize = 64;
/// CAN FD flag: bit rate switch (`CANFD_BRS`), as in candump's flags nibble.
pub const CANFD_BRS: u8 = 0x01;
/// CAN FD flag: error state indicator (`CANFD_ESI`).
pub const CANFD_ESI: u8 = 0x02;
/// CAN FD flag: FD frame (`CANFD_FDF`), set by newer kernels and tools.
pub const CANFD_FDF: u8 = 0x04;

/// Whether `len` bytes is a length a CAN FD frame can have (0-8, 12, 16, 20, 24, 32, 48, 64).
pub fn is_fd_len(len: usize) -> bool {
    matches!(len, 0..=8 | 12 | 16 | 20 | 24 | 32 | 48 | 64)
}

/// A CAN frame: a classic data, remote or error frame of up to 8 data bytes, or a CAN FD data
/// frame of up to 64.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CanFrame {
    /// Identifier (11 or 29 bits). For error frames: the error class bits as an extended id.
    id: Id,
    /// Payload; bytes beyond `len` are 0.
    data: [u8; CANFD_MAX_LEN],
    /// [byte] data length (classic: the DLC 0-8, for remote frames the requested length; FD:
    /// one of the FD lengths).
    len: u8,
    /// Remote transmission request.
    remote: bool,
    /// Error frame (the identifier holds the error class, the data the details).
    error: bool,
    /// A CAN FD frame.
    fd: bool,
    /// CAN FD flags nibble (`CANFD_BRS`, `CANFD_ESI`, `CANFD_FDF`); 0 for classic frames.
    fd_flags: u8,
}

impl Default for CanFrame {
    fn default() -> Self {
        CanFrame {
            id: Id::Standard(StandardId::ZERO),
            data: [0; CANFD_MAX_LEN],
            len: 0,
            remote: false,
            error: false,
            fd: false,
            fd_flags: 0,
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
        Self::data_frame(id, extended, data, false, 0)
    }

    /// A CAN FD data frame with the flags nibble `flags` (`CANFD_BRS` | `CANFD_ESI` |
    /// `CANFD_FDF`); `None` when `data` is not a CAN FD length ([`is_fd_len`]), `flags` has
    /// bits above the nibble, or `id` does not fit its format.
    pub fn new_fd(id: u32, extended: bool, data: &[u8], flags: u8) -> Option<CanFrame> {
        if !is_fd_len(data.len()) || flags > 0x0F {
            return None;
        }
        Self::data_frame(id, extended, data, true, flags)
    }

    fn data_frame(
        id: u32,
        extended: bool,
        data: &[u8],
        fd: bool,
        fd_flags: u8,
    ) -> Option<CanFrame> {
        let mut d = [0u8; CANFD_MAX_LEN];
        d.get_mut(..data.len())?.copy_from_slice(data);
        Some(CanFrame {
            id: make_id(id, extended)?,
            data: d,
            len: data.len() as u8,
            fd,
            fd_flags,
            ..CanFrame::default()
        })
    }

    /// A remote frame requesting `dlc` bytes; `None` for a bad id or `dlc > 8`.
    pub fn new_remote(id: u32, extended: bool, dlc: usize) -> Option<CanFrame> {
        if dlc > 8 {
            return None;
        }
        Some(CanFrame {
            id: make_id(id, extended)?,
            len: dlc as u8,
            remote: true,
            ..CanFrame::default()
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

    /// [byte] data length (for remote frames: the requested length; for FD frames the
    /// length in bytes, not the 4-bit code).
    pub fn dlc(&self) -> usize {
        usize::from(self.len)
    }

    /// A CAN FD frame.
    pub fn is_fd(&self) -> bool {
        self.fd
    }

    /// The CAN FD flags nibble (`CANFD_BRS`, `CANFD_ESI`, `CANFD_FDF`); 0 for classic frames.
    pub fn fd_flags(&self) -> u8 {
        self.fd_flags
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
    /// Convert any [`embedded_can::Frame`] (e.g. a SocketCAN frame) of up to 8 bytes. Error
    /// frames are not expressible through that trait; transports that see them build them
    /// with [`CanFrame::new_error`], and FD frames with [`CanFrame::new_fd`].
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

    #[test]
    fn fd_frames_carry_up_to_64_bytes_at_the_fd_lengths() {
        let data: Vec<u8> = (0..64).collect();
        for len in 0..=64 {
            let f = CanFrame::new_fd(0x123, false, &data[..len], CANFD_BRS);
            assert_eq!(f.is_some(), is_fd_len(len), "{len}");
            if let Some(f) = f {
                assert!(f.is_fd() && f.fd_flags() == CANFD_BRS && f.data() == &data[..len]);
                assert!(!f.is_remote() && !f.is_error());
            }
        }
        assert!(CanFrame::new_fd(1, false, &[0; 12], 0x10).is_none());
        // A classic frame is not an FD frame with the same bytes.
        let c = CanFrame::new(1, false, &[1, 2]).unwrap();
        let d = CanFrame::new_fd(1, false, &[1, 2], 0).unwrap();
        assert!(!c.is_fd() && c != d);
        assert!(CanFrame::new(1, false, &data[..12]).is_none());
    }
}
