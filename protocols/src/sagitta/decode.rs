//! Stream decoder: SLIP deframing, address, checksum, telemetry id.

use super::frame::{checksum, MessageType, Solution, ADDRESS, SOLUTION_ID, SOLUTION_LEN};
use crate::slip::{Candidate, Deframer};
use crate::{DecodeStats, Decoder};

/// Bound on one unescaped frame. The longest Sagitta telemetry (histograms, centroid lists)
/// stays under 400 bytes (c2a-aobc `SAGITTA_RX_MAX_FRAME_SIZE` = 368); anything longer is
/// line noise without delimiters and is dropped as `overflow`.
pub const MAX_FRAME: usize = 1024;

/// Decodes a Sagitta byte stream into [`Solution`] frames.
///
/// Counts: `bad_checksum` (XXH32 mismatch), `bad_length` (a solution id with the wrong
/// length, or a frame too short to hold a hash), `ignored` (a well-formed frame of another
/// type or telemetry id), `invalid` (a bad SLIP escape), `overflow` (a body over
/// [`MAX_FRAME`]), `resyncs`/`skipped_bytes` (bytes between delimiters that do not start with
/// the tracker address — noise, or the tail of a frame whose start was missed).
#[derive(Debug, Clone)]
pub struct SagittaDecoder {
    deframer: Deframer,
    stats: DecodeStats,
}

impl Default for SagittaDecoder {
    fn default() -> Self {
        Self::new()
    }
}

impl SagittaDecoder {
    /// A decoder for the tracker at [`ADDRESS`]; Sagitta needs no configuration.
    pub fn new() -> Self {
        Self {
            deframer: Deframer::new(MAX_FRAME),
            stats: DecodeStats::default(),
        }
    }
}

fn is_solution(b: &[u8]) -> bool {
    MessageType::from_byte(b[1]).is_some() && b[2] == SOLUTION_ID
}

fn classify(b: &[u8], stats: &mut DecodeStats) -> Option<Solution> {
    // Nearly every frame is a solution: settle that case first, with one length test and on
    // a fixed-size array (no bounds checks). The general path below counts it the same way.
    if let Ok(frame) = <&[u8; SOLUTION_LEN]>::try_from(b) {
        if frame[0] == ADDRESS && is_solution(frame) {
            let (body, hash) = frame.split_at(SOLUTION_LEN - 4);
            return solution(frame, checksum(body).to_le_bytes() == hash, stats);
        }
    }
    let n = b.len();
    if b.first() != Some(&ADDRESS) {
        stats.resyncs += 1;
        stats.skipped_bytes += n as u64;
        return None;
    }
    if n < 7 {
        stats.bad_length += 1;
        return None;
    }
    let (body, hash) = b.split_at(n - 4);
    let sum_ok = checksum(body).to_le_bytes() == hash;
    if !is_solution(b) {
        if sum_ok {
            stats.ignored += 1;
        } else {
            stats.bad_checksum += 1;
        }
        return None;
    }
    let Ok(frame) = <&[u8; SOLUTION_LEN]>::try_from(b) else {
        stats.bad_length += 1;
        return None;
    };
    solution(frame, sum_ok, stats)
}

/// A solution frame of the right length, its checksum tested (`sum_ok`): counted and read.
fn solution(frame: &[u8; SOLUTION_LEN], sum_ok: bool, stats: &mut DecodeStats) -> Option<Solution> {
    if !sum_ok {
        stats.bad_checksum += 1;
        return None;
    }
    let sol = Solution::parse(frame);
    if sol.is_some() {
        stats.frames += 1;
    }
    sol
}

impl SagittaDecoder {
    /// [`Decoder::feed`] without collecting: `on_solution` gets each solution as its frame
    /// completes.
    pub fn feed_each(&mut self, bytes: &[u8], mut on_solution: impl FnMut(Solution)) {
        let Self { deframer, stats } = self;
        deframer.push(bytes, |c| match c {
            Candidate::Frame(b) => {
                if let Some(sol) = classify(b, stats) {
                    on_solution(sol);
                }
            }
            Candidate::Overflow => stats.overflow += 1,
            Candidate::BadEscape => stats.invalid += 1,
        });
    }
}

impl Decoder for SagittaDecoder {
    type Frame = Solution;

    fn feed(&mut self, bytes: &[u8]) -> Vec<Solution> {
        // Room for every solution that can end in `bytes` (each takes SOLUTION_LEN bytes or
        // more and a delimiter on the wire, plus one begun in an earlier piece): an 8 kB piece
        // then fills one allocation instead of regrowing it five times. Small pieces
        // allocate on demand.
        let cap = if bytes.len() > SOLUTION_LEN {
            bytes.len() / (SOLUTION_LEN + 1) + 1
        } else {
            0
        };
        let mut out = Vec::with_capacity(cap);
        self.feed_each(bytes, |sol| out.push(sol));
        out
    }

    fn stats(&self) -> &DecodeStats {
        &self.stats
    }
}
