//! The dotted key of a value of a scene, found from the value itself: [`Keys::of`] walks the
//! scene with its own `Serialize` implementation — the one that writes scene files, so its
//! names are the file's, renames included (`closed_loop` is `loop`) — and records where in
//! memory each field, list entry and `Some` value lies; [`Keys::key`] then names the value a
//! reference points to. The validation code therefore names no key as text: it passes the value
//! it checks (`&s.growth.sigma_um`), and a renamed field, or a new serde name, is named right in
//! every message without anyone remembering to.
//!
//! A value is told apart from the struct it opens (same address) by its size, and where two
//! share both (a struct of one field), the deeper key wins: the checks are on leaves. A list's
//! entries are named by their fields only (`stimulus.epochs.1.duration_s`): serde hands the
//! entries themselves over through a reference of its own.

use serde::Serialize;
use serde::ser::{self, Impossible};

/// Every key of one scene, by address.
#[derive(Debug, Default)]
pub struct Keys {
    /// (address, size in bytes, dotted key), in the order serialized.
    entries: Vec<(usize, usize, String)>,
}

impl Keys {
    /// The keys of `value` (a scene), each at the address of its value.
    pub fn of<T: Serialize>(value: &T) -> Keys {
        let mut keys = Keys::default();
        let mut walker = Walker {
            path: Vec::new(),
            keys: &mut keys,
        };
        // Serializing into nothing cannot fail; a custom impl that does leaves fewer keys,
        // and `key` then says it does not know one.
        let _ = value.serialize(&mut walker);
        keys
    }

    /// The dotted key of the value `v` points to, if it is part of the scene walked.
    pub fn key<V: ?Sized>(&self, v: &V) -> Option<&str> {
        let at = address(v);
        let size = std::mem::size_of_val(v);
        self.entries
            .iter()
            .filter(|(a, s, _)| *a == at && *s == size)
            .max_by_key(|(_, _, k)| k.matches('.').count())
            .map(|(_, _, k)| k.as_str())
    }

    /// Every key recorded (for tests).
    pub fn all(&self) -> impl Iterator<Item = &str> {
        self.entries.iter().map(|(_, _, k)| k.as_str())
    }
}

fn address<V: ?Sized>(v: &V) -> usize {
    (v as *const V).cast::<()>() as usize
}

/// Walks a value, recording the key of everything it passes.
struct Walker<'k> {
    path: Vec<String>,
    keys: &'k mut Keys,
}

impl Walker<'_> {
    /// Record `v` at the current path and walk into it.
    fn here<V: ?Sized + Serialize>(&mut self, v: &V) -> Result<(), Error> {
        self.keys
            .entries
            .push((address(v), std::mem::size_of_val(v), self.path.join(".")));
        v.serialize(self)
    }

    /// Record `v` at the current path plus `segment`, and walk into it.
    fn child<V: ?Sized + Serialize>(&mut self, segment: String, v: &V) -> Result<(), Error> {
        self.path.push(segment);
        let r = self.here(v);
        self.path.pop();
        r
    }
}

/// The walker's error: never produced by the walker itself.
#[derive(Debug)]
pub struct Error(String);

impl std::fmt::Display for Error {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for Error {}

impl ser::Error for Error {
    fn custom<T: std::fmt::Display>(msg: T) -> Self {
        Error(msg.to_string())
    }
}

/// A compound value being walked: its next list index, and for maps the key just given.
struct Compound<'w, 'k> {
    walker: &'w mut Walker<'k>,
    index: usize,
    key: Option<String>,
}

impl<'w, 'k> Compound<'w, 'k> {
    fn new(walker: &'w mut Walker<'k>) -> Self {
        Compound {
            walker,
            index: 0,
            key: None,
        }
    }

    fn element<V: ?Sized + Serialize>(&mut self, v: &V) -> Result<(), Error> {
        let i = self.index;
        self.index += 1;
        self.walker.child(i.to_string(), v)
    }
}

impl<'w, 'k> ser::Serializer for &'w mut Walker<'k> {
    type Ok = ();
    type Error = Error;
    type SerializeSeq = Compound<'w, 'k>;
    type SerializeTuple = Compound<'w, 'k>;
    type SerializeTupleStruct = Compound<'w, 'k>;
    type SerializeTupleVariant = Compound<'w, 'k>;
    type SerializeMap = Compound<'w, 'k>;
    type SerializeStruct = Compound<'w, 'k>;
    type SerializeStructVariant = Compound<'w, 'k>;

    fn serialize_bool(self, _: bool) -> Result<(), Error> {
        Ok(())
    }
    fn serialize_i8(self, _: i8) -> Result<(), Error> {
        Ok(())
    }
    fn serialize_i16(self, _: i16) -> Result<(), Error> {
        Ok(())
    }
    fn serialize_i32(self, _: i32) -> Result<(), Error> {
        Ok(())
    }
    fn serialize_i64(self, _: i64) -> Result<(), Error> {
        Ok(())
    }
    fn serialize_u8(self, _: u8) -> Result<(), Error> {
        Ok(())
    }
    fn serialize_u16(self, _: u16) -> Result<(), Error> {
        Ok(())
    }
    fn serialize_u32(self, _: u32) -> Result<(), Error> {
        Ok(())
    }
    fn serialize_u64(self, _: u64) -> Result<(), Error> {
        Ok(())
    }
    fn serialize_f32(self, _: f32) -> Result<(), Error> {
        Ok(())
    }
    fn serialize_f64(self, _: f64) -> Result<(), Error> {
        Ok(())
    }
    fn serialize_char(self, _: char) -> Result<(), Error> {
        Ok(())
    }
    fn serialize_str(self, _: &str) -> Result<(), Error> {
        Ok(())
    }
    fn serialize_bytes(self, _: &[u8]) -> Result<(), Error> {
        Ok(())
    }
    fn serialize_none(self) -> Result<(), Error> {
        Ok(())
    }
    /// The value inside an `Option` has the option's key.
    fn serialize_some<V: ?Sized + Serialize>(self, v: &V) -> Result<(), Error> {
        self.here(v)
    }
    fn serialize_unit(self) -> Result<(), Error> {
        Ok(())
    }
    fn serialize_unit_struct(self, _: &'static str) -> Result<(), Error> {
        Ok(())
    }
    fn serialize_unit_variant(self, _: &'static str, _: u32, _: &'static str) -> Result<(), Error> {
        Ok(())
    }
    fn serialize_newtype_struct<V: ?Sized + Serialize>(
        self,
        _: &'static str,
        v: &V,
    ) -> Result<(), Error> {
        self.here(v)
    }
    fn serialize_newtype_variant<V: ?Sized + Serialize>(
        self,
        _: &'static str,
        _: u32,
        variant: &'static str,
        v: &V,
    ) -> Result<(), Error> {
        self.child(variant.to_string(), v)
    }
    fn serialize_seq(self, _: Option<usize>) -> Result<Compound<'w, 'k>, Error> {
        Ok(Compound::new(self))
    }
    fn serialize_tuple(self, _: usize) -> Result<Compound<'w, 'k>, Error> {
        Ok(Compound::new(self))
    }
    fn serialize_tuple_struct(self, _: &'static str, _: usize) -> Result<Compound<'w, 'k>, Error> {
        Ok(Compound::new(self))
    }
    fn serialize_tuple_variant(
        self,
        _: &'static str,
        _: u32,
        variant: &'static str,
        _: usize,
    ) -> Result<Compound<'w, 'k>, Error> {
        self.path.push(variant.to_string());
        Ok(Compound::new(self))
    }
    fn serialize_map(self, _: Option<usize>) -> Result<Compound<'w, 'k>, Error> {
        Ok(Compound::new(self))
    }
    fn serialize_struct(self, _: &'static str, _: usize) -> Result<Compound<'w, 'k>, Error> {
        Ok(Compound::new(self))
    }
    fn serialize_struct_variant(
        self,
        _: &'static str,
        _: u32,
        variant: &'static str,
        _: usize,
    ) -> Result<Compound<'w, 'k>, Error> {
        self.path.push(variant.to_string());
        Ok(Compound::new(self))
    }
}

impl ser::SerializeSeq for Compound<'_, '_> {
    type Ok = ();
    type Error = Error;
    fn serialize_element<V: ?Sized + Serialize>(&mut self, v: &V) -> Result<(), Error> {
        self.element(v)
    }
    fn end(self) -> Result<(), Error> {
        Ok(())
    }
}

impl ser::SerializeTuple for Compound<'_, '_> {
    type Ok = ();
    type Error = Error;
    fn serialize_element<V: ?Sized + Serialize>(&mut self, v: &V) -> Result<(), Error> {
        self.element(v)
    }
    fn end(self) -> Result<(), Error> {
        Ok(())
    }
}

impl ser::SerializeTupleStruct for Compound<'_, '_> {
    type Ok = ();
    type Error = Error;
    fn serialize_field<V: ?Sized + Serialize>(&mut self, v: &V) -> Result<(), Error> {
        self.element(v)
    }
    fn end(self) -> Result<(), Error> {
        Ok(())
    }
}

impl ser::SerializeTupleVariant for Compound<'_, '_> {
    type Ok = ();
    type Error = Error;
    fn serialize_field<V: ?Sized + Serialize>(&mut self, v: &V) -> Result<(), Error> {
        self.element(v)
    }
    fn end(self) -> Result<(), Error> {
        self.walker.path.pop();
        Ok(())
    }
}

impl ser::SerializeMap for Compound<'_, '_> {
    type Ok = ();
    type Error = Error;
    fn serialize_key<V: ?Sized + Serialize>(&mut self, key: &V) -> Result<(), Error> {
        self.key = Some(key.serialize(KeyName)?);
        Ok(())
    }
    fn serialize_value<V: ?Sized + Serialize>(&mut self, v: &V) -> Result<(), Error> {
        let key = self.key.take().unwrap_or_default();
        self.walker.child(key, v)
    }
    fn end(self) -> Result<(), Error> {
        Ok(())
    }
}

impl ser::SerializeStruct for Compound<'_, '_> {
    type Ok = ();
    type Error = Error;
    fn serialize_field<V: ?Sized + Serialize>(
        &mut self,
        key: &'static str,
        v: &V,
    ) -> Result<(), Error> {
        self.walker.child(key.to_string(), v)
    }
    fn end(self) -> Result<(), Error> {
        Ok(())
    }
}

impl ser::SerializeStructVariant for Compound<'_, '_> {
    type Ok = ();
    type Error = Error;
    fn serialize_field<V: ?Sized + Serialize>(
        &mut self,
        key: &'static str,
        v: &V,
    ) -> Result<(), Error> {
        self.walker.child(key.to_string(), v)
    }
    fn end(self) -> Result<(), Error> {
        self.walker.path.pop();
        Ok(())
    }
}

/// A map key as text (a scene's maps are keyed by strings).
struct KeyName;

impl ser::Serializer for KeyName {
    type Ok = String;
    type Error = Error;
    type SerializeSeq = Impossible<String, Error>;
    type SerializeTuple = Impossible<String, Error>;
    type SerializeTupleStruct = Impossible<String, Error>;
    type SerializeTupleVariant = Impossible<String, Error>;
    type SerializeMap = Impossible<String, Error>;
    type SerializeStruct = Impossible<String, Error>;
    type SerializeStructVariant = Impossible<String, Error>;

    fn serialize_str(self, v: &str) -> Result<String, Error> {
        Ok(v.to_string())
    }
    fn serialize_bool(self, v: bool) -> Result<String, Error> {
        Ok(v.to_string())
    }
    fn serialize_i8(self, v: i8) -> Result<String, Error> {
        Ok(v.to_string())
    }
    fn serialize_i16(self, v: i16) -> Result<String, Error> {
        Ok(v.to_string())
    }
    fn serialize_i32(self, v: i32) -> Result<String, Error> {
        Ok(v.to_string())
    }
    fn serialize_i64(self, v: i64) -> Result<String, Error> {
        Ok(v.to_string())
    }
    fn serialize_u8(self, v: u8) -> Result<String, Error> {
        Ok(v.to_string())
    }
    fn serialize_u16(self, v: u16) -> Result<String, Error> {
        Ok(v.to_string())
    }
    fn serialize_u32(self, v: u32) -> Result<String, Error> {
        Ok(v.to_string())
    }
    fn serialize_u64(self, v: u64) -> Result<String, Error> {
        Ok(v.to_string())
    }
    fn serialize_f32(self, v: f32) -> Result<String, Error> {
        Ok(v.to_string())
    }
    fn serialize_f64(self, v: f64) -> Result<String, Error> {
        Ok(v.to_string())
    }
    fn serialize_char(self, v: char) -> Result<String, Error> {
        Ok(v.to_string())
    }
    fn serialize_unit_variant(
        self,
        _: &'static str,
        _: u32,
        variant: &'static str,
    ) -> Result<String, Error> {
        Ok(variant.to_string())
    }
    fn serialize_bytes(self, _: &[u8]) -> Result<String, Error> {
        Err(ser::Error::custom("a map key of bytes"))
    }
    fn serialize_none(self) -> Result<String, Error> {
        Err(ser::Error::custom("a map key of none"))
    }
    fn serialize_some<V: ?Sized + Serialize>(self, v: &V) -> Result<String, Error> {
        v.serialize(self)
    }
    fn serialize_unit(self) -> Result<String, Error> {
        Err(ser::Error::custom("a map key of ()"))
    }
    fn serialize_unit_struct(self, name: &'static str) -> Result<String, Error> {
        Ok(name.to_string())
    }
    fn serialize_newtype_struct<V: ?Sized + Serialize>(
        self,
        _: &'static str,
        v: &V,
    ) -> Result<String, Error> {
        v.serialize(self)
    }
    fn serialize_newtype_variant<V: ?Sized + Serialize>(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: &V,
    ) -> Result<String, Error> {
        Err(ser::Error::custom("a map key of an enum with data"))
    }
    fn serialize_seq(self, _: Option<usize>) -> Result<Self::SerializeSeq, Error> {
        Err(ser::Error::custom("a map key of a list"))
    }
    fn serialize_tuple(self, _: usize) -> Result<Self::SerializeTuple, Error> {
        Err(ser::Error::custom("a map key of a tuple"))
    }
    fn serialize_tuple_struct(
        self,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeTupleStruct, Error> {
        Err(ser::Error::custom("a map key of a tuple"))
    }
    fn serialize_tuple_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeTupleVariant, Error> {
        Err(ser::Error::custom("a map key of a tuple"))
    }
    fn serialize_map(self, _: Option<usize>) -> Result<Self::SerializeMap, Error> {
        Err(ser::Error::custom("a map key of a map"))
    }
    fn serialize_struct(self, _: &'static str, _: usize) -> Result<Self::SerializeStruct, Error> {
        Err(ser::Error::custom("a map key of a struct"))
    }
    fn serialize_struct_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeStructVariant, Error> {
        Err(ser::Error::custom("a map key of a struct"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{Epoch, PadSet, Scene};

    #[test]
    fn values_are_named_by_their_scene_keys() {
        let mut s = Scene::default();
        s.run.duration_s = Some(3.0);
        s.stimulus.epochs = vec![
            Epoch {
                duration_s: 1.0,
                pads: PadSet::Named("none".into()),
            },
            Epoch {
                duration_s: 2.0,
                pads: PadSet::Named("left".into()),
            },
        ];
        let k = Keys::of(&s);
        assert_eq!(k.key(&s.growth.sigma_um), Some("growth.sigma_um"));
        assert_eq!(k.key(&s.dish.size_um), Some("dish.size_um"));
        assert_eq!(k.key(&s.dish), Some("dish"));
        // serde's names, not Rust's: `closed_loop` is written `loop`.
        assert_eq!(k.key(&s.closed_loop.duration_s), Some("loop.duration_s"));
        assert_eq!(
            k.key(&s.stimulus.epochs[1].duration_s),
            Some("stimulus.epochs.1.duration_s")
        );
        // A list's entries themselves are walked through a reference serde makes on the way
        // (`collect_seq`), so only their fields are named; the list is.
        assert_eq!(k.key(&s.stimulus.epochs), Some("stimulus.epochs"));
        // The value inside an Option is its key too.
        let inner = s.run.duration_s.as_ref().unwrap();
        assert_eq!(k.key(inner), Some("run.duration_s"));
        assert_eq!(k.key(&s.run.duration_s), Some("run.duration_s"));
        assert_eq!(
            k.key(&s.arm.manus.axis_signs[2]),
            Some("arm.manus.axis_signs.2")
        );
        // Not part of the scene.
        let elsewhere = 1.0f64;
        assert_eq!(k.key(&elsewhere), None);
    }

    #[test]
    fn every_written_key_is_recorded() {
        // Every leaf key of the scene as a file writes it is among the recorded keys.
        let s = Scene::default();
        let k = Keys::of(&s);
        let recorded: std::collections::HashSet<&str> = k.all().collect();
        let table = toml::Table::try_from(&s).unwrap();
        fn leaves(t: &toml::Table, prefix: &str, out: &mut Vec<String>) {
            for (key, v) in t {
                let key = if prefix.is_empty() {
                    key.clone()
                } else {
                    format!("{prefix}.{key}")
                };
                match v {
                    toml::Value::Table(t) => leaves(t, &key, out),
                    _ => out.push(key),
                }
            }
        }
        let mut all = Vec::new();
        leaves(&table, "", &mut all);
        assert!(all.len() > 100, "{}", all.len());
        for key in all {
            assert!(recorded.contains(key.as_str()), "{key} not recorded");
        }
    }
}
