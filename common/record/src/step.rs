//! The `/step` message: a protobuf schema made by `foxglove::Encode`, so Foxglove's Plot panel
//! can plot `/step.reward` or `/step.action[3]`, and its decoder for replay.

use foxglove::Encode;

/// One env step as recorded: the raw observation the policy saw, the unclipped action it
/// took, and what came back.
#[derive(Clone, Debug, Default, PartialEq, Encode)]
pub struct Step {
    /// Global env index.
    pub env: u32,
    /// The episode's sequence number within its file.
    pub episode: u32,
    /// Step index within the episode.
    pub t: u32,
    pub obs: Vec<f32>,
    pub action: Vec<f32>,
    pub reward: f32,
    pub terminated: bool,
    pub truncated: bool,
    pub diverged: bool,
}

#[derive(Debug, thiserror::Error)]
#[error("malformed /step message: {0}")]
pub struct DecodeError(&'static str);

fn varint(buf: &mut &[u8]) -> Result<u64, DecodeError> {
    let mut v = 0u64;
    for shift in (0..64).step_by(7) {
        let (&b, rest) = buf.split_first().ok_or(DecodeError("truncated varint"))?;
        *buf = rest;
        v |= u64::from(b & 0x7f) << shift;
        if b & 0x80 == 0 {
            return Ok(v);
        }
    }
    Err(DecodeError("varint too long"))
}

fn fixed32(buf: &mut &[u8]) -> Result<f32, DecodeError> {
    if buf.len() < 4 {
        return Err(DecodeError("truncated float"));
    }
    let (head, rest) = buf.split_at(4);
    *buf = rest;
    Ok(f32::from_le_bytes([head[0], head[1], head[2], head[3]]))
}

fn floats(wire: u64, buf: &mut &[u8], out: &mut Vec<f32>) -> Result<(), DecodeError> {
    match wire {
        5 => out.push(fixed32(buf)?),
        2 => {
            let n = varint(buf)? as usize;
            if buf.len() < n || !n.is_multiple_of(4) {
                return Err(DecodeError("bad packed floats"));
            }
            let (mut packed, rest) = buf.split_at(n);
            *buf = rest;
            while !packed.is_empty() {
                out.push(fixed32(&mut packed)?);
            }
        }
        _ => return Err(DecodeError("unexpected wire type for a float")),
    }
    Ok(())
}

impl Step {
    /// Decodes the protobuf encoding [`Encode::encode`] wrote (fields numbered in declaration
    /// order; unknown fields are an error).
    pub fn decode(mut buf: &[u8]) -> Result<Step, DecodeError> {
        let mut s = Step::default();
        while !buf.is_empty() {
            let key = varint(&mut buf)?;
            let (field, wire) = (key >> 3, key & 7);
            let b = &mut buf;
            match (field, wire) {
                (1, 0) => s.env = varint(b)? as u32,
                (2, 0) => s.episode = varint(b)? as u32,
                (3, 0) => s.t = varint(b)? as u32,
                (4, _) => floats(wire, b, &mut s.obs)?,
                (5, _) => floats(wire, b, &mut s.action)?,
                (6, 5) => s.reward = fixed32(b)?,
                (7, 0) => s.terminated = varint(b)? != 0,
                (8, 0) => s.truncated = varint(b)? != 0,
                (9, 0) => s.diverged = varint(b)? != 0,
                _ => return Err(DecodeError("unknown field")),
            }
        }
        Ok(s)
    }

    /// The protobuf bytes of this step.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut buf = Vec::with_capacity(self.encoded_len().unwrap_or(64));
        self.encode(&mut buf).expect("a Vec grows as needed");
        buf
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decode_inverts_the_derived_encoding() {
        let s = Step {
            env: 3,
            episode: 7,
            t: 99,
            obs: vec![0.5, -1.25, f32::MIN_POSITIVE, 1e30],
            action: vec![2.0, -0.0],
            reward: -0.75,
            terminated: false,
            truncated: true,
            diverged: false,
        };
        assert_eq!(Step::decode(&s.to_bytes()).expect("decodes"), s);
        assert_eq!(
            Step::decode(&Step::default().to_bytes()).expect("decodes"),
            Step::default()
        );
        assert!(Step::decode(&[0xff]).is_err());
    }
}
