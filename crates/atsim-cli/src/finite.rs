//! The last guard of the result writers: a serialiser that walks a result and finds the first
//! NaN or infinite number in it, with its key path (`fuel.l_per_100km`), so that no file or
//! printout shows one (JSON would silently turn it into `null`).

use serde::ser::{self, Serialize};
use std::fmt;

/// Why the walk stopped: a non-finite number at a path, or a custom error of a `Serialize` impl.
#[derive(Debug)]
pub struct Found(pub String);

impl fmt::Display for Found {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for Found {}

impl ser::Error for Found {
    fn custom<T: fmt::Display>(msg: T) -> Self {
        Found(msg.to_string())
    }
}

/// Refuses `value` if any number in it is NaN or infinite; the error names the key path.
pub fn check<T: Serialize + ?Sized>(what: &str, value: &T) -> anyhow::Result<()> {
    let mut w = Walker { path: Vec::new() };
    value.serialize(&mut w).map_err(|Found(m)| {
        anyhow::anyhow!("{what}: a result is not a finite number ({m}): the input is outside what the model computes; nothing was written")
    })
}

struct Walker {
    path: Vec<String>,
}

impl Walker {
    fn float(&self, v: f64) -> Result<(), Found> {
        if v.is_finite() {
            Ok(())
        } else {
            let mut p = String::new();
            for seg in &self.path {
                if !p.is_empty() && !seg.starts_with('[') {
                    p.push('.');
                }
                p.push_str(seg);
            }
            if p.is_empty() {
                p = "the value".into();
            }
            Err(Found(format!("{p} = {v}")))
        }
    }

    fn nested<T: Serialize + ?Sized>(&mut self, key: String, v: &T) -> Result<(), Found> {
        self.path.push(key);
        v.serialize(&mut *self)?;
        self.path.pop();
        Ok(())
    }
}

macro_rules! ok_scalars {
    ($($name:ident: $t:ty),*) => {
        $(fn $name(self, _v: $t) -> Result<(), Found> { Ok(()) })*
    };
}

impl<'a> ser::Serializer for &'a mut Walker {
    type Ok = ();
    type Error = Found;
    type SerializeSeq = Seq<'a>;
    type SerializeTuple = Seq<'a>;
    type SerializeTupleStruct = Seq<'a>;
    type SerializeTupleVariant = Seq<'a>;
    type SerializeMap = Map<'a>;
    type SerializeStruct = Seq<'a>;
    type SerializeStructVariant = Seq<'a>;

    ok_scalars!(serialize_bool: bool, serialize_i8: i8, serialize_i16: i16, serialize_i32: i32,
        serialize_i64: i64, serialize_u8: u8, serialize_u16: u16, serialize_u32: u32,
        serialize_u64: u64, serialize_char: char, serialize_str: &str, serialize_bytes: &[u8]);

    fn serialize_f32(self, v: f32) -> Result<(), Found> {
        self.float(f64::from(v))
    }
    fn serialize_f64(self, v: f64) -> Result<(), Found> {
        self.float(v)
    }
    fn serialize_none(self) -> Result<(), Found> {
        Ok(())
    }
    fn serialize_some<T: Serialize + ?Sized>(self, v: &T) -> Result<(), Found> {
        v.serialize(self)
    }
    fn serialize_unit(self) -> Result<(), Found> {
        Ok(())
    }
    fn serialize_unit_struct(self, _: &'static str) -> Result<(), Found> {
        Ok(())
    }
    fn serialize_unit_variant(self, _: &'static str, _: u32, _: &'static str) -> Result<(), Found> {
        Ok(())
    }
    fn serialize_newtype_struct<T: Serialize + ?Sized>(
        self,
        _: &'static str,
        v: &T,
    ) -> Result<(), Found> {
        v.serialize(self)
    }
    fn serialize_newtype_variant<T: Serialize + ?Sized>(
        self,
        _: &'static str,
        _: u32,
        variant: &'static str,
        v: &T,
    ) -> Result<(), Found> {
        self.nested(variant.to_string(), v)
    }
    fn serialize_seq(self, _: Option<usize>) -> Result<Seq<'a>, Found> {
        Ok(Seq { w: self, i: 0 })
    }
    fn serialize_tuple(self, _: usize) -> Result<Seq<'a>, Found> {
        Ok(Seq { w: self, i: 0 })
    }
    fn serialize_tuple_struct(self, _: &'static str, _: usize) -> Result<Seq<'a>, Found> {
        Ok(Seq { w: self, i: 0 })
    }
    fn serialize_tuple_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Seq<'a>, Found> {
        Ok(Seq { w: self, i: 0 })
    }
    fn serialize_map(self, _: Option<usize>) -> Result<Map<'a>, Found> {
        Ok(Map {
            w: self,
            key: String::new(),
        })
    }
    fn serialize_struct(self, _: &'static str, _: usize) -> Result<Seq<'a>, Found> {
        Ok(Seq { w: self, i: 0 })
    }
    fn serialize_struct_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Seq<'a>, Found> {
        Ok(Seq { w: self, i: 0 })
    }
}

/// Sequences, tuples and structs: elements by index, fields by name.
pub struct Seq<'a> {
    w: &'a mut Walker,
    i: usize,
}

impl Seq<'_> {
    fn element<T: Serialize + ?Sized>(&mut self, v: &T) -> Result<(), Found> {
        let i = self.i;
        self.i += 1;
        self.w.nested(format!("[{i}]"), v)
    }
}

macro_rules! seq_like {
    ($($tr:ident :: $m:ident),*) => {
        $(impl ser::$tr for Seq<'_> {
            type Ok = ();
            type Error = Found;
            fn $m<T: Serialize + ?Sized>(&mut self, v: &T) -> Result<(), Found> {
                self.element(v)
            }
            fn end(self) -> Result<(), Found> {
                Ok(())
            }
        })*
    };
}
seq_like!(
    SerializeSeq::serialize_element,
    SerializeTuple::serialize_element,
    SerializeTupleStruct::serialize_field,
    SerializeTupleVariant::serialize_field
);

macro_rules! struct_like {
    ($($tr:ident),*) => {
        $(impl ser::$tr for Seq<'_> {
            type Ok = ();
            type Error = Found;
            fn serialize_field<T: Serialize + ?Sized>(
                &mut self,
                key: &'static str,
                v: &T,
            ) -> Result<(), Found> {
                self.w.nested(key.to_string(), v)
            }
            fn end(self) -> Result<(), Found> {
                Ok(())
            }
        })*
    };
}
struct_like!(SerializeStruct, SerializeStructVariant);

/// Maps: values under their key's text.
pub struct Map<'a> {
    w: &'a mut Walker,
    key: String,
}

impl ser::SerializeMap for Map<'_> {
    type Ok = ();
    type Error = Found;
    fn serialize_key<T: Serialize + ?Sized>(&mut self, key: &T) -> Result<(), Found> {
        self.key = serde_json::to_value(key)
            .ok()
            .and_then(|v| v.as_str().map(str::to_string))
            .unwrap_or_else(|| "?".into());
        Ok(())
    }
    fn serialize_value<T: Serialize + ?Sized>(&mut self, v: &T) -> Result<(), Found> {
        let key = std::mem::take(&mut self.key);
        self.w.nested(key, v)
    }
    fn end(self) -> Result<(), Found> {
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::check;

    #[derive(serde::Serialize)]
    struct Fuel {
        l_per_100km: f64,
        phases: Vec<f64>,
    }

    #[derive(serde::Serialize)]
    struct Summary {
        name: String,
        fuel: Option<Fuel>,
        speed: f64,
    }

    #[test]
    fn finds_the_first_non_finite_number_with_its_path() {
        let ok = Summary {
            name: "x".into(),
            fuel: Some(Fuel {
                l_per_100km: 6.8,
                phases: vec![1.0, 2.0],
            }),
            speed: 3.0,
        };
        assert!(check("summary.json", &ok).is_ok());
        let bad = Summary {
            fuel: Some(Fuel {
                l_per_100km: 6.8,
                phases: vec![1.0, f64::NAN],
            }),
            ..ok
        };
        let e = check("summary.json", &bad).unwrap_err().to_string();
        assert!(e.contains("fuel.phases[1] = NaN"), "{e}");
        let inf = Summary {
            name: "y".into(),
            fuel: None,
            speed: f64::INFINITY,
        };
        let e = check("summary.json", &inf).unwrap_err().to_string();
        assert!(e.contains("speed = inf"), "{e}");
        let map = serde_json::json!({"a": {"b": 1.0}});
        assert!(check("m", &map).is_ok());
    }
}
