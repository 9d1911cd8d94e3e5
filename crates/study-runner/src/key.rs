//! Content hashes and unit keys: SHA-256 (the `sha2` crate) over length-prefixed fields.
//!
//! Every field is fed as its length (8 bytes, little endian) followed by its bytes, so
//! `["ab", "c"]` and `["a", "bc"]` hash differently. A unit's key ([`unit_key`]) is the first
//! 8 bytes of the digest of its stage name and the canonical JSON of its job spec
//! ([`canonical_json`]: object keys sorted at every level, numbers as `serde_json` writes them,
//! which round-trip), shown as 16 hex digits in directory names; [`hash_hex`] identifies
//! texts in manifests and specs (the whole digest as 64 hex digits).

use serde::Serialize;
use serde_json::Value;
use sha2::{Digest, Sha256};

/// SHA-256 over a sequence of length-prefixed fields.
#[derive(Clone)]
pub struct KeyHasher(Sha256);

impl KeyHasher {
    /// A hasher whose first field is `namespace`.
    pub fn new(namespace: &str) -> KeyHasher {
        let mut h = KeyHasher(Sha256::new());
        h.bytes(namespace.as_bytes());
        h
    }

    /// Adds one length-prefixed field.
    pub fn bytes(&mut self, bytes: &[u8]) -> &mut Self {
        self.0.update((bytes.len() as u64).to_le_bytes());
        self.0.update(bytes);
        self
    }

    /// Adds a string field.
    pub fn str(&mut self, s: &str) -> &mut Self {
        self.bytes(s.as_bytes())
    }

    /// The whole digest.
    fn digest(&self) -> [u8; 32] {
        self.0.clone().finalize().into()
    }

    /// The first 8 bytes of the digest (big endian): a unit key.
    pub fn finish(&self) -> u64 {
        let d = self.digest();
        u64::from_be_bytes([d[0], d[1], d[2], d[3], d[4], d[5], d[6], d[7]])
    }

    /// The whole digest as 64 lower-case hex digits.
    pub fn finish_hex(&self) -> String {
        self.digest().iter().map(|b| format!("{b:02x}")).collect()
    }
}

/// Content hash of a sequence of byte strings (namespace `content`), as 64 hex digits.
pub fn hash_hex(parts: &[&[u8]]) -> String {
    let mut h = KeyHasher::new("content");
    for part in parts {
        h.bytes(part);
    }
    h.finish_hex()
}

/// The canonical JSON text of a value: its `serde_json` form with the keys of every object
/// sorted, no whitespace. Two specs with the same fields and values give the same text
/// whatever the declaration order of their fields.
pub fn canonical_json<T: Serialize + ?Sized>(value: &T) -> serde_json::Result<String> {
    fn write(v: &Value, out: &mut String) {
        match v {
            Value::Object(map) => {
                let mut entries: Vec<(&String, &Value)> = map.iter().collect();
                entries.sort_by(|a, b| a.0.cmp(b.0));
                out.push('{');
                for (i, (k, v)) in entries.into_iter().enumerate() {
                    if i > 0 {
                        out.push(',');
                    }
                    out.push_str(&Value::String(k.clone()).to_string());
                    out.push(':');
                    write(v, out);
                }
                out.push('}');
            }
            Value::Array(items) => {
                out.push('[');
                for (i, v) in items.iter().enumerate() {
                    if i > 0 {
                        out.push(',');
                    }
                    write(v, out);
                }
                out.push(']');
            }
            scalar => out.push_str(&scalar.to_string()),
        }
    }
    let mut out = String::new();
    write(&serde_json::to_value(value)?, &mut out);
    Ok(out)
}

/// The key of a unit of stage `stage` whose inputs are `spec`: the first 8 bytes of the
/// SHA-256 of (`unit`, `stage`, the canonical JSON of `spec`).
pub fn unit_key<T: Serialize + ?Sized>(stage: &str, spec: &T) -> serde_json::Result<u64> {
    Ok(KeyHasher::new("unit").str(stage).str(&canonical_json(spec)?).finish())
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

    #[derive(Serialize)]
    struct Ab {
        b: Option<u32>,
        a: Vec<f64>,
    }

    #[derive(Serialize)]
    struct Ba {
        a: Vec<f64>,
        b: Option<u32>,
    }

    #[test]
    fn the_canonical_json_sorts_keys_and_keeps_values() {
        let ab = Ab { b: None, a: vec![0.1, 1e-8] };
        assert_eq!(canonical_json(&ab).unwrap(), r#"{"a":[0.1,1e-8],"b":null}"#);
        let ba = Ba { a: vec![0.1, 1e-8], b: None };
        assert_eq!(unit_key("s", &ab).unwrap(), unit_key("s", &ba).unwrap());
        // Another stage, another value: another key.
        assert_ne!(unit_key("s", &ab).unwrap(), unit_key("t", &ab).unwrap());
        let other = Ab { b: Some(0), a: vec![0.1, 1e-8] };
        assert_ne!(unit_key("s", &ab).unwrap(), unit_key("s", &other).unwrap());
        // Nested maps are sorted too.
        let v = serde_json::json!({"z": {"y": 1, "x": [ {"b": 2, "a": 1} ]}});
        assert_eq!(canonical_json(&v).unwrap(), r#"{"z":{"x":[{"a":1,"b":2}],"y":1}}"#);
    }
}
