//! Episodes as a NumPy `.npz` archive: what a `command` pair on a gymnasium pipeline
//! reads (`docs/continuous-protocol.md`, "A command's training file"), so a user's trainer
//! needs only `numpy.load`, no reader of flow's episodes file.
//!
//! The archive is an uncompressed zip (`numpy.savez`'s layout) of `.npy` version 1.0
//! members, one per array:
//!
//! | member | dtype | shape |
//! |---|---|---|
//! | `observations`, `next_observations` | `<f4` | `T x obs_dim` |
//! | `actions` | `<f4` | `T x act_dim` |
//! | `rewards` | `<f4` | `T` |
//! | `terminals` | `<f4` | `T`: 1 at the last step of an episode that ended in a terminal state |
//! | `timeouts` | `<f4` | `T`: 1 at the last step of an episode cut at the time limit |
//! | `episode_lengths` | `<i8` | the number of episodes |
//! | `env` | `<U` | a 0-d string: the gymnasium id, empty when unknown |
//!
//! `terminals` and `timeouts` are d3rlpy's (and D4RL's) names: `d3rlpy.dataset.MDPDataset(
//! observations, actions, rewards, terminals, timeouts)` takes the arrays as they are.

use super::Episodes;
use crate::error::{Error, Result};

/// The members' names, in the archive's order.
pub const MEMBERS: &[&str] = &[
    "observations",
    "actions",
    "rewards",
    "next_observations",
    "terminals",
    "timeouts",
    "episode_lengths",
    "env",
];

/// The `.npz` bytes of `e`.
pub fn to_npz(e: &Episodes) -> Result<Vec<u8>> {
    let h = &e.header;
    let (t, od, ad) = (h.steps, h.obs_dim, h.act_dim);
    let mut terminals = vec![0f32; t];
    let mut timeouts = vec![0f32; t];
    let mut end = 0;
    for ep in &h.episodes {
        end += ep.len;
        let last = end - 1;
        if ep.terminal {
            terminals[last] = 1.0;
        } else {
            timeouts[last] = 1.0;
        }
    }
    let lengths: Vec<u8> = h
        .episodes
        .iter()
        .flat_map(|ep| (ep.len as i64).to_le_bytes())
        .collect();
    let env = h.env.as_deref().unwrap_or_default();
    let env_bytes: Vec<u8> = env
        .chars()
        .flat_map(|c| u32::from(c).to_le_bytes())
        .collect();
    let members = [
        npy("<f4", &[t, od], &f32s(&e.observations)),
        npy("<f4", &[t, ad], &f32s(&e.actions)),
        npy("<f4", &[t], &f32s(&e.rewards)),
        npy("<f4", &[t, od], &f32s(&e.next_observations)),
        npy("<f4", &[t], &f32s(&terminals)),
        npy("<f4", &[t], &f32s(&timeouts)),
        npy("<i8", &[h.episodes.len()], &lengths),
        npy(&format!("<U{}", env.chars().count().max(1)), &[], &{
            let mut b = env_bytes;
            b.resize(b.len().max(4), 0);
            b
        }),
    ];
    zip(MEMBERS.iter().zip(members.iter()))
}

fn f32s(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// One `.npy` (version 1.0) file: magic, header length, the header dict padded with spaces
/// to a multiple of 64 bytes and ended by a newline, then the C-order data.
fn npy(descr: &str, shape: &[usize], data: &[u8]) -> Vec<u8> {
    let shape = match shape {
        [] => "()".to_string(),
        [n] => format!("({n},)"),
        dims => format!(
            "({})",
            dims.iter()
                .map(|d| d.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    };
    let mut header = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape}, }}");
    let unpadded = 10 + header.len() + 1;
    header.push_str(&" ".repeat((64 - unpadded % 64) % 64));
    header.push('\n');
    let mut out = Vec::with_capacity(10 + header.len() + data.len());
    out.extend_from_slice(b"\x93NUMPY\x01\x00");
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    out.extend_from_slice(data);
    out
}

/// An uncompressed zip of `(name.npy, bytes)` members (no zip64: every member and the whole
/// archive must stay under 4 GiB).
fn zip<'a>(members: impl Iterator<Item = (&'a &'a str, &'a Vec<u8>)>) -> Result<Vec<u8>> {
    let too_big = || Error::Data("the episodes are too large for a .npz (4 GiB)".into());
    let u32_of = |n: usize| u32::try_from(n).map_err(|_| too_big());
    let mut out = Vec::new();
    let mut central = Vec::new();
    let mut count = 0u16;
    for (name, data) in members {
        let name = format!("{name}.npy");
        let crc = crc32(data);
        let offset = u32_of(out.len())?;
        let size = u32_of(data.len())?;
        // Local file header: version 2.0, no flags, stored, no time stamp.
        let fixed = |sig: u32, central: bool| {
            let mut h = Vec::new();
            h.extend_from_slice(&sig.to_le_bytes());
            if central {
                h.extend_from_slice(&20u16.to_le_bytes()); // made by
            }
            for v in [20u16, 0, 0, 0, 0x21] {
                h.extend_from_slice(&v.to_le_bytes()); // needed, flags, method, time, date
            }
            h.extend_from_slice(&crc.to_le_bytes());
            h.extend_from_slice(&size.to_le_bytes());
            h.extend_from_slice(&size.to_le_bytes());
            h.extend_from_slice(&(name.len() as u16).to_le_bytes());
            h.extend_from_slice(&0u16.to_le_bytes()); // extra
            h
        };
        out.extend(fixed(0x0403_4b50, false));
        out.extend_from_slice(name.as_bytes());
        out.extend_from_slice(data);
        central.extend(fixed(0x0201_4b50, true));
        for v in [0u16, 0, 0] {
            central.extend_from_slice(&v.to_le_bytes()); // comment, disk, internal attrs
        }
        central.extend_from_slice(&0u32.to_le_bytes()); // external attrs
        central.extend_from_slice(&offset.to_le_bytes());
        central.extend_from_slice(name.as_bytes());
        count += 1;
    }
    let cd_offset = u32_of(out.len())?;
    let cd_size = u32_of(central.len())?;
    out.extend_from_slice(&central);
    out.extend_from_slice(&0x0605_4b50u32.to_le_bytes());
    for v in [0u16, 0, count, count] {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out.extend_from_slice(&cd_size.to_le_bytes());
    out.extend_from_slice(&cd_offset.to_le_bytes());
    out.extend_from_slice(&0u16.to_le_bytes());
    u32_of(out.len())?;
    Ok(out)
}

/// The CRC-32 (IEEE, reflected, as zip and PNG use) of `data`.
fn crc32(data: &[u8]) -> u32 {
    const TABLE: [u32; 256] = {
        let mut t = [0u32; 256];
        let mut i = 0;
        while i < 256 {
            let mut c = i as u32;
            let mut k = 0;
            while k < 8 {
                c = if c & 1 != 0 {
                    0xEDB8_8320 ^ (c >> 1)
                } else {
                    c >> 1
                };
                k += 1;
            }
            t[i] = c;
            i += 1;
        }
        t
    };
    !data.iter().fold(!0u32, |c, &b| {
        TABLE[((c ^ u32::from(b)) & 0xFF) as usize] ^ (c >> 8)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc32_matches_the_standard_check_value() {
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
        assert_eq!(crc32(b""), 0);
    }

    #[test]
    fn npy_headers_are_padded_to_64_bytes() {
        let b = npy("<f4", &[3, 2], &[0; 24]);
        let hlen = u16::from_le_bytes([b[8], b[9]]) as usize;
        assert_eq!((10 + hlen) % 64, 0);
        let header = std::str::from_utf8(&b[10..10 + hlen]).unwrap();
        assert!(header.starts_with("{'descr': '<f4', 'fortran_order': False, 'shape': (3, 2), }"));
        assert!(header.ends_with('\n'));
        assert_eq!(b.len(), 10 + hlen + 24);
        assert!(String::from_utf8_lossy(&npy("<i8", &[5], &[])).contains("'shape': (5,)"));
        assert!(String::from_utf8_lossy(&npy("<U3", &[], &[])).contains("'shape': ()"));
    }

    /// Every member is where the central directory says, with its CRC, and the flags mark
    /// each episode's end as the header says.
    #[test]
    fn the_archive_lists_every_member_with_its_crc() {
        let e = crate::data::episodes::tests::small();
        let z = to_npz(&e).unwrap();
        let eocd = z.len() - 22;
        assert_eq!(&z[eocd..eocd + 4], &0x0605_4b50u32.to_le_bytes());
        let n = u16::from_le_bytes([z[eocd + 10], z[eocd + 11]]) as usize;
        assert_eq!(n, MEMBERS.len());
        let mut at = u32::from_le_bytes(z[eocd + 16..eocd + 20].try_into().unwrap()) as usize;
        let u32_at = |i: usize| u32::from_le_bytes(z[i..i + 4].try_into().unwrap());
        let u16_at = |i: usize| u16::from_le_bytes([z[i], z[i + 1]]) as usize;
        let mut flags = Vec::new();
        for name in MEMBERS {
            assert_eq!(u32_at(at), 0x0201_4b50);
            let (crc, size) = (u32_at(at + 16), u32_at(at + 20) as usize);
            let len = u16_at(at + 28);
            assert_eq!(&z[at + 46..at + 46 + len], format!("{name}.npy").as_bytes());
            let local = u32_at(at + 42) as usize;
            let data = &z[local + 30 + len..local + 30 + len + size];
            assert_eq!(crc32(data), crc, "{name}");
            assert_eq!(&data[..6], b"\x93NUMPY");
            if matches!(*name, "terminals" | "timeouts") {
                let hlen = u16::from_le_bytes([data[8], data[9]]) as usize;
                let v: Vec<f32> = data[10 + hlen..]
                    .chunks(4)
                    .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
                    .collect();
                flags.push(v);
            }
            at += 46 + len;
        }
        let mut end = 0;
        for ep in &e.header.episodes {
            end += ep.len;
            assert_eq!(flags[0][end - 1], if ep.terminal { 1.0 } else { 0.0 });
            assert_eq!(flags[1][end - 1], if ep.terminal { 0.0 } else { 1.0 });
        }
        let ones: f32 = flags[0].iter().chain(&flags[1]).sum();
        assert_eq!(ones as usize, e.header.episodes.len());
    }
}
