//! What the live process publishes: values by the model's names, checked against the
//! model's types before anything reaches the address space.

use opcua::types::{Variant, VariantScalarTypeId};

use crate::model::{self, Ty, Var};

/// One published value.
#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    /// Double.
    Double(f64),
    /// UInt32.
    UInt32(u32),
    /// UInt64.
    UInt64(u64),
    /// Int64.
    Int64(i64),
    /// Boolean.
    Bool(bool),
    /// String.
    Str(String),
    /// Double[].
    Doubles(Vec<f64>),
    /// Boolean[].
    Bools(Vec<bool>),
    /// UInt32[].
    UInt32s(Vec<u32>),
}

impl Value {
    fn fits(&self, v: &Var) -> bool {
        matches!(
            (self, v.ty, v.array),
            (Value::Double(_), Ty::Double, false)
                | (Value::UInt32(_), Ty::UInt32, false)
                | (Value::UInt64(_), Ty::UInt64, false)
                | (Value::Int64(_), Ty::Int64, false)
                | (Value::Bool(_), Ty::Boolean, false)
                | (Value::Str(_), Ty::String, false)
                | (Value::Doubles(_), Ty::Double, true)
                | (Value::Bools(_), Ty::Boolean, true)
                | (Value::UInt32s(_), Ty::UInt32, true)
        )
    }

    pub(crate) fn variant(&self) -> Variant {
        match self {
            Value::Double(x) => Variant::Double(*x),
            Value::UInt32(x) => Variant::UInt32(*x),
            Value::UInt64(x) => Variant::UInt64(*x),
            Value::Int64(x) => Variant::Int64(*x),
            Value::Bool(x) => Variant::Boolean(*x),
            Value::Str(s) => Variant::from(s.as_str()),
            Value::Doubles(x) => Variant::from((VariantScalarTypeId::Double, x.clone())),
            Value::Bools(x) => Variant::from((VariantScalarTypeId::Boolean, x.clone())),
            Value::UInt32s(x) => Variant::from((VariantScalarTypeId::UInt32, x.clone())),
        }
    }
}

/// The initial value of a variable of the model (zero, empty, NaN for an unknown Double).
pub(crate) fn initial(v: &Var) -> Variant {
    let scalar = |t: Ty| match t {
        Ty::Double => Value::Double(f64::NAN),
        Ty::UInt32 => Value::UInt32(0),
        Ty::UInt64 => Value::UInt64(0),
        Ty::Int64 => Value::Int64(0),
        Ty::Boolean => Value::Bool(false),
        Ty::String => Value::Str(String::new()),
    };
    match (v.ty, v.array) {
        (Ty::Double, true) => Value::Doubles(Vec::new()).variant(),
        (Ty::Boolean, true) => Value::Bools(Vec::new()).variant(),
        (Ty::UInt32, true) => Value::UInt32s(Vec::new()).variant(),
        (t, _) => scalar(t).variant(),
    }
}

/// A set of values to publish at once (one update of the address space).
#[derive(Clone, Debug, Default)]
pub struct Outputs {
    pub(crate) values: Vec<(&'static Var, Value)>,
    errors: Vec<String>,
}

impl Outputs {
    /// An empty set.
    pub fn new() -> Outputs {
        Outputs::default()
    }

    /// Sets `folder.name` (an output of the model) to `value`. A name the model lacks, an
    /// input, or a value of another type is kept out and reported by [`Outputs::errors`].
    pub fn set(&mut self, folder: &str, name: &str, value: Value) -> &mut Outputs {
        match model::find(folder, name) {
            Some(v) if v.input => self.errors.push(format!(
                "{folder}.{name} is written by the controller, not published"
            )),
            Some(v) if value.fits(v) => self.values.push((v, value)),
            Some(v) => self.errors.push(format!(
                "{folder}.{name} is {:?}{}, not {value:?}",
                v.ty,
                if v.array { "[]" } else { "" }
            )),
            None => self
                .errors
                .push(format!("{folder}.{name} is not in the model")),
        }
        self
    }

    /// What [`Outputs::set`] kept out (a bug in the publisher: tests assert it is empty).
    pub fn errors(&self) -> &[String] {
        &self.errors
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_are_checked_against_the_model() {
        let mut o = Outputs::new();
        o.set("Detection", "UnderCells", Value::UInt64(3))
            .set("Detection", "UnderCells", Value::Double(3.0))
            .set("Controller", "Heartbeat", Value::UInt32(1))
            .set("Detection", "Nothing", Value::Bool(true))
            .set("Released", "Theta1_deg", Value::Doubles(vec![1.0]));
        assert_eq!(o.values.len(), 2);
        assert_eq!(o.errors().len(), 3, "{:?}", o.errors());
    }
}
