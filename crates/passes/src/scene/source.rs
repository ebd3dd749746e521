//! Raw bytes behind a glTF document: the GLB container, `data:` URIs, external
//! files and the buffers they fill.
//!
//! The gltf crate's own GLB reader and importer are not used: its reader
//! allocates the size the header claims before checking it, and its importer's
//! errors do not say which buffer failed. Here every length is checked against
//! bytes that really exist before anything is allocated.

use std::borrow::Cow;
use std::io::Read;
use std::path::{Path, PathBuf};

use super::error::{BufferProblem, ElementRef, SceneError};

/// Largest buffer accepted, in bytes. Far above any scene this renderer
/// handles, low enough that a bogus `byteLength` cannot exhaust memory.
pub(crate) const MAX_BUFFER_BYTES: u64 = 1 << 31;

const GLB_MAGIC: &[u8; 4] = b"glTF";
const CHUNK_JSON: u32 = 0x4E4F_534A;
const CHUNK_BIN: u32 = 0x004E_4942;

/// The two parts of a glTF file: its JSON and, for GLB, the binary chunk.
pub(crate) struct Container<'a> {
    pub json: &'a [u8],
    pub bin: Option<&'a [u8]>,
}

fn read_u32(bytes: &[u8], at: usize) -> Option<u32> {
    let chunk = bytes.get(at..at.checked_add(4)?)?;
    Some(u32::from_le_bytes([chunk[0], chunk[1], chunk[2], chunk[3]]))
}

/// Splits GLB into JSON and BIN chunks; anything else is taken as glTF JSON.
pub(crate) fn split_container<'a>(
    bytes: &'a [u8],
    file: &str,
) -> Result<Container<'a>, SceneError> {
    if !bytes.starts_with(GLB_MAGIC) {
        return Ok(Container {
            json: bytes,
            bin: None,
        });
    }
    let fail = |reason: String| SceneError::Container {
        file: file.to_owned(),
        reason,
    };
    let header = |at| read_u32(bytes, at).ok_or_else(|| fail("truncated 12-byte header".into()));
    let version = header(4)?;
    if version == 1 {
        // GLB version 1 is the KHR_binary_glTF container of glTF 1.0.
        return Err(SceneError::UnsupportedVersion {
            file: file.to_owned(),
            version: "1.0".to_owned(),
            evidence: "the GLB header's container version 1".to_owned(),
        });
    }
    if version != 2 {
        return Err(fail(format!("version {version}, only 2 is supported")));
    }
    let length = header(8)? as usize;
    if length > bytes.len() || length < 12 {
        return Err(fail(format!(
            "header declares {length} bytes but the file has {}",
            bytes.len()
        )));
    }
    let bytes = &bytes[..length];
    let mut at = 12usize;
    let mut json = None;
    let mut bin = None;
    let mut chunk_index = 0usize;
    while at < bytes.len() {
        let (Some(chunk_len), Some(chunk_type)) = (read_u32(bytes, at), read_u32(bytes, at + 4))
        else {
            return Err(fail(format!("truncated header of chunk {chunk_index}")));
        };
        let start = at + 8;
        let data = start
            .checked_add(chunk_len as usize)
            .and_then(|end| bytes.get(start..end))
            .ok_or_else(|| {
                fail(format!(
                    "chunk {chunk_index} declares {chunk_len} bytes but only {} remain",
                    bytes.len().saturating_sub(start)
                ))
            })?;
        match (chunk_index, chunk_type) {
            (0, CHUNK_JSON) => json = Some(data),
            (0, _) => return Err(fail("the first chunk is not JSON".into())),
            (1, CHUNK_BIN) => bin = Some(data),
            // The specification asks readers to skip chunk types they do not know.
            _ => {}
        }
        at = start + data.len();
        chunk_index += 1;
    }
    let json = json.ok_or_else(|| fail("no JSON chunk".into()))?;
    Ok(Container { json, bin })
}

/// Decodes standard base64 (padding optional). Written here because the
/// only base64 crate in the tree is an old major version pulled in by gltf.
fn decode_base64(text: &str) -> Result<Vec<u8>, String> {
    fn value(c: u8) -> Option<u32> {
        match c {
            b'A'..=b'Z' => Some(u32::from(c - b'A')),
            b'a'..=b'z' => Some(u32::from(c - b'a') + 26),
            b'0'..=b'9' => Some(u32::from(c - b'0') + 52),
            b'+' | b'-' => Some(62),
            b'/' | b'_' => Some(63),
            _ => None,
        }
    }
    let body = text.trim_end_matches('=');
    let mut out = Vec::with_capacity(body.len() / 4 * 3 + 3);
    let mut acc = 0u32;
    let mut bits = 0u32;
    for (i, c) in body.bytes().enumerate() {
        let v = value(c).ok_or_else(|| format!("invalid base64 character at offset {i}"))?;
        acc = (acc << 6) | v;
        bits += 6;
        if bits >= 8 {
            bits -= 8;
            out.push((acc >> bits) as u8);
            acc &= (1 << bits) - 1;
        }
    }
    if bits >= 6 {
        return Err("base64 data ends mid-byte".into());
    }
    Ok(out)
}

/// Decodes `%XX` escapes in a relative URI so it can name a file.
fn percent_decode(uri: &str) -> String {
    let bytes = uri.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        let hex = bytes
            .get(i + 1..i + 3)
            .and_then(|h| std::str::from_utf8(h).ok())
            .and_then(|h| u8::from_str_radix(h, 16).ok());
        match (bytes[i], hex) {
            (b'%', Some(b)) => {
                out.push(b);
                i += 3;
            }
            (c, _) => {
                out.push(c);
                i += 1;
            }
        }
    }
    String::from_utf8_lossy(&out).into_owned()
}

/// Where a URI points.
pub(crate) enum UriTarget {
    /// Bytes decoded from a `data:` URI.
    Data(Vec<u8>),
    /// A file relative to the glTF file.
    File(PathBuf),
}

/// Resolves a URI to data or a file; `Err` carries a [`BufferProblem`] the
/// caller attributes to its element.
pub(crate) fn resolve_uri(uri: &str, base: Option<&Path>) -> Result<UriTarget, BufferProblem> {
    if let Some(rest) = uri.strip_prefix("data:") {
        let (meta, payload) = rest
            .split_once(',')
            .ok_or_else(|| BufferProblem::BadDataUri {
                reason: "no ',' separates the media type from the data".into(),
            })?;
        if !meta.ends_with(";base64") {
            return Err(BufferProblem::BadDataUri {
                reason: "only base64 data URIs are supported".into(),
            });
        }
        return decode_base64(payload)
            .map(UriTarget::Data)
            .map_err(|reason| BufferProblem::BadDataUri { reason });
    }
    // A scheme is letters, digits, '+', '-' or '.' before the first ':'; a
    // relative path has a '/' or nothing before any ':'.
    if let Some((scheme, _)) = uri.split_once(':') {
        if !scheme.is_empty()
            && scheme
                .bytes()
                .all(|c| c.is_ascii_alphanumeric() || matches!(c, b'+' | b'-' | b'.'))
        {
            return Err(BufferProblem::UnsupportedUri {
                uri: uri.to_owned(),
            });
        }
    }
    let base = base.ok_or_else(|| BufferProblem::ExternalInMemory {
        uri: uri.to_owned(),
    })?;
    Ok(UriTarget::File(base.join(percent_decode(uri))))
}

/// Reads at most `limit` bytes of a file without trusting the caller's size:
/// the allocation is bounded by the file's real length.
pub(crate) fn read_file_prefix(path: &Path, limit: u64) -> std::io::Result<Vec<u8>> {
    let file = std::fs::File::open(path)?;
    let real = file.metadata()?.len();
    let mut out = Vec::with_capacity(real.min(limit) as usize);
    file.take(limit).read_to_end(&mut out)?;
    Ok(out)
}

/// The document's buffers, resolved on first use so that a missing file only
/// matters when something actually reads from it.
pub(crate) struct Buffers<'a> {
    file: &'a str,
    base: Option<&'a Path>,
    bin: Option<&'a [u8]>,
    slots: Vec<Option<Cow<'a, [u8]>>>,
}

impl<'a> Buffers<'a> {
    pub fn new(
        document: &gltf::Document,
        file: &'a str,
        base: Option<&'a Path>,
        bin: Option<&'a [u8]>,
    ) -> Self {
        Self {
            file,
            base,
            bin,
            slots: document.buffers().map(|_| None).collect(),
        }
    }

    /// The bytes of buffer `buffer` (exactly `byteLength` of them).
    pub fn get(&mut self, buffer: &gltf::Buffer) -> Result<&[u8], SceneError> {
        let index = buffer.index();
        let missing = matches!(self.slots.get(index), Some(None));
        if missing {
            let data = self.load(buffer)?;
            if let Some(slot) = self.slots.get_mut(index) {
                *slot = Some(data);
            }
        }
        match self.slots.get(index) {
            Some(Some(data)) => Ok(data),
            // Unreachable for buffers of this document; reported rather than assumed.
            _ => Err(self.error(
                buffer,
                BufferProblem::Truncated {
                    expected: buffer.length() as u64,
                    actual: 0,
                },
            )),
        }
    }

    fn error(&self, buffer: &gltf::Buffer, problem: BufferProblem) -> SceneError {
        SceneError::Buffer {
            file: self.file.to_owned(),
            buffer: ElementRef::new(buffer.index(), buffer.name()),
            problem,
        }
    }

    fn load(&self, buffer: &gltf::Buffer) -> Result<Cow<'a, [u8]>, SceneError> {
        let expected = buffer.length() as u64;
        if expected > MAX_BUFFER_BYTES {
            return Err(self.error(
                buffer,
                BufferProblem::TooLarge {
                    length: expected,
                    limit: MAX_BUFFER_BYTES,
                },
            ));
        }
        let data: Cow<'a, [u8]> = match buffer.source() {
            gltf::buffer::Source::Bin => match self.bin {
                Some(bin) => Cow::Borrowed(bin),
                None => return Err(self.error(buffer, BufferProblem::MissingBinChunk)),
            },
            gltf::buffer::Source::Uri(uri) => {
                match resolve_uri(uri, self.base).map_err(|p| self.error(buffer, p))? {
                    UriTarget::Data(bytes) => Cow::Owned(bytes),
                    UriTarget::File(path) => match read_file_prefix(&path, expected) {
                        Ok(bytes) => Cow::Owned(bytes),
                        Err(source) => {
                            return Err(
                                self.error(buffer, BufferProblem::Unreadable { path, source })
                            )
                        }
                    },
                }
            }
        };
        let actual = data.len() as u64;
        if actual < expected {
            return Err(self.error(buffer, BufferProblem::Truncated { expected, actual }));
        }
        // Padding after byteLength (GLB chunks are padded to 4 bytes) is not data.
        Ok(match data {
            Cow::Borrowed(b) => Cow::Borrowed(&b[..expected as usize]),
            Cow::Owned(mut v) => {
                v.truncate(expected as usize);
                Cow::Owned(v)
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_round_values() {
        assert_eq!(decode_base64("TWFu").unwrap(), b"Man");
        assert_eq!(decode_base64("TWE=").unwrap(), b"Ma");
        assert_eq!(decode_base64("TQ==").unwrap(), b"M");
        assert_eq!(decode_base64("").unwrap(), b"");
        assert!(decode_base64("T").is_err());
        assert!(decode_base64("TW!u").is_err());
    }

    #[test]
    fn percent_decoding() {
        assert_eq!(percent_decode("a%20b.bin"), "a b.bin");
        assert_eq!(percent_decode("100%"), "100%");
        assert_eq!(percent_decode("%zz"), "%zz");
    }

    #[test]
    fn uri_schemes() {
        let base = Path::new("/x");
        assert!(matches!(
            resolve_uri("http://example.com/a.bin", Some(base)),
            Err(BufferProblem::UnsupportedUri { .. })
        ));
        assert!(matches!(
            resolve_uri("a.bin", None),
            Err(BufferProblem::ExternalInMemory { .. })
        ));
        assert!(matches!(
            resolve_uri("dir/a.bin", Some(base)),
            Ok(UriTarget::File(p)) if p == Path::new("/x/dir/a.bin")
        ));
        assert!(matches!(
            resolve_uri("data:application/octet-stream;base64,TWFu", None),
            Ok(UriTarget::Data(d)) if d == b"Man"
        ));
    }

    #[test]
    fn glb_header_checks() {
        let f = "t.glb";
        assert!(split_container(b"glTF", f).is_err());
        let mut glb = b"glTF".to_vec();
        glb.extend(2u32.to_le_bytes());
        glb.extend(1000u32.to_le_bytes());
        assert!(split_container(&glb, f).is_err());
        let mut glb = b"glTF".to_vec();
        glb.extend(2u32.to_le_bytes());
        glb.extend(4u32.to_le_bytes());
        assert!(split_container(&glb, f).is_err());
        // A chunk claiming more bytes than remain.
        let mut glb = b"glTF".to_vec();
        glb.extend(2u32.to_le_bytes());
        glb.extend(24u32.to_le_bytes());
        glb.extend(u32::MAX.to_le_bytes());
        glb.extend(CHUNK_JSON.to_le_bytes());
        glb.extend(b"{}  ");
        assert!(split_container(&glb, f).is_err());
    }
}
