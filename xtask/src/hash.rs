//! The one content hash of xtask: SHA-256 (the `sha2` crate) over length-prefixed fields.
//!
//! Every field is fed as its length (8 bytes, little endian) followed by its bytes, so
//! `["ab", "c"]` and `["a", "bc"]` hash differently. [`KeyHasher`] keys the units of the
//! `reproduce-paper` artefact store (the first 8 bytes of the digest, shown as 16 hex digits in
//! directory names); [`hash_hex`] identifies texts in manifests and summaries (the whole digest
//! as 64 hex digits).

use sha2::{Digest, Sha256};

/// SHA-256 over a sequence of length-prefixed fields.
#[derive(Clone)]
pub(crate) struct KeyHasher(Sha256);

impl KeyHasher {
    /// A hasher whose first field is `namespace`.
    pub(crate) fn new(namespace: &str) -> KeyHasher {
        let mut h = KeyHasher(Sha256::new());
        h.bytes(namespace.as_bytes());
        h
    }

    /// Adds one length-prefixed field.
    pub(crate) fn bytes(&mut self, bytes: &[u8]) -> &mut Self {
        self.0.update((bytes.len() as u64).to_le_bytes());
        self.0.update(bytes);
        self
    }

    /// Adds a string field.
    pub(crate) fn str(&mut self, s: &str) -> &mut Self {
        self.bytes(s.as_bytes())
    }

    /// The whole digest.
    fn digest(&self) -> [u8; 32] {
        self.0.clone().finalize().into()
    }

    /// The first 8 bytes of the digest (big endian): a unit key.
    pub(crate) fn finish(&self) -> u64 {
        let d = self.digest();
        u64::from_be_bytes([d[0], d[1], d[2], d[3], d[4], d[5], d[6], d[7]])
    }

    /// The whole digest as 64 lower-case hex digits.
    pub(crate) fn finish_hex(&self) -> String {
        self.digest().iter().map(|b| format!("{b:02x}")).collect()
    }
}

/// Content hash of a sequence of byte strings (namespace `content`), as 64 hex digits.
pub(crate) fn hash_hex(parts: &[&[u8]]) -> String {
    let mut h = KeyHasher::new("content");
    for part in parts {
        h.bytes(part);
    }
    h.finish_hex()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fields_are_length_prefixed_and_the_hash_is_stable() {
        let a = KeyHasher::new("x").str("ab").str("c").finish();
        let b = KeyHasher::new("x").str("a").str("bc").finish();
        assert_ne!(a, b);
        assert_eq!(a, KeyHasher::new("x").str("ab").str("c").finish());
        assert_ne!(hash_hex(&[b"ab", b"c"]), hash_hex(&[b"a", b"bc"]));
        assert_eq!(hash_hex(&[b""]).len(), 64);
        // The key is the digest's first 16 hex digits.
        let h = KeyHasher::new("x");
        assert!(h.finish_hex().starts_with(&format!("{:016x}", h.finish())));
    }

    /// Pinned: the framing is SHA-256 of (len, bytes) pairs; a change re-keys every unit.
    #[test]
    fn the_framing_is_pinned() {
        let mut framed = Vec::new();
        for f in [b"content".as_slice(), b"abc"] {
            framed.extend((f.len() as u64).to_le_bytes());
            framed.extend(f);
        }
        let direct: String = Sha256::digest(&framed).iter().map(|b| format!("{b:02x}")).collect();
        assert_eq!(hash_hex(&[b"abc"]), direct);
    }
}
