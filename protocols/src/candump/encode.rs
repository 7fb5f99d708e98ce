//! Writing candump log lines, as `candump -l` does (`lib.c`, `sprint_canframe`).

use embedded_can::Id;

use super::frame::{CanFrame, Precision, Record, CAN_ERR_FLAG, CAN_ERR_MASK};

const HEX_UPPER: &[u8; 16] = b"0123456789ABCDEF";

fn put_hex(out: &mut Vec<u8>, v: u32, digits: u32) {
    for i in (0..digits).rev() {
        out.push(HEX_UPPER[((v >> (4 * i)) & 0xF) as usize]);
    }
}

fn put_id(out: &mut Vec<u8>, id: Id) {
    match id {
        Id::Standard(s) => put_hex(out, u32::from(s.as_raw()), 3),
        Id::Extended(e) => put_hex(out, e.as_raw(), 8),
    }
}

fn put_data(out: &mut Vec<u8>, data: &[u8]) {
    for &b in data {
        out.push(HEX_UPPER[usize::from(b >> 4)]);
        out.push(HEX_UPPER[usize::from(b & 0xF)]);
    }
}

fn put_decimal(out: &mut Vec<u8>, v: u64, min_digits: usize) {
    let mut buf = [b'0'; 20];
    let mut n = 0;
    let mut v = v;
    loop {
        buf[19 - n] = b'0' + (v % 10) as u8;
        n += 1;
        v /= 10;
        if v == 0 {
            break;
        }
    }
    let n = n.max(min_digits.min(20));
    out.extend_from_slice(&buf[20 - n..]);
}

/// Appends `record` as one log line with its newline: `(%010u.%06u) iface frame`, or nine
/// decimals when the record's time stamp has [`Precision::Nanos`]. Hex digits are upper case,
/// data without separators; a remote frame of length 0 is written `R`.
pub fn write_record(out: &mut Vec<u8>, record: &Record) {
    out.push(b'(');
    put_decimal(out, record.time.secs, 10);
    out.push(b'.');
    let nanos = u64::from(record.time.nanos.min(999_999_999));
    match record.time.precision {
        Precision::Micros => put_decimal(out, nanos / 1000, 6),
        Precision::Nanos => put_decimal(out, nanos, 9),
    }
    out.extend_from_slice(b") ");
    out.extend_from_slice(record.iface.as_str().as_bytes());
    out.push(b' ');
    match &record.frame {
        CanFrame::Data { id, data } => {
            put_id(out, *id);
            out.push(b'#');
            put_data(out, data.as_slice());
        }
        CanFrame::Remote { id, len } => {
            put_id(out, *id);
            out.extend_from_slice(b"#R");
            if (1..=8).contains(len) {
                out.push(b'0' + len);
            }
        }
        CanFrame::Fd { id, flags, data } => {
            put_id(out, *id);
            out.extend_from_slice(b"##");
            out.push(HEX_UPPER[usize::from(flags & 0xF)]);
            put_data(out, data.as_slice());
        }
        CanFrame::Error(e) => {
            put_hex(out, CAN_ERR_FLAG | (e.class & CAN_ERR_MASK), 8);
            out.push(b'#');
            put_data(out, e.data.as_slice());
        }
    }
    out.push(b'\n');
}
