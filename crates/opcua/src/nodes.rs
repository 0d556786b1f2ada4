//! cutmap's node manager: the model's nodes in the address space, the controller's
//! writes (strokes, heartbeat) and method calls passed to the live process with who made
//! them, and the values the live process publishes.
//!
//! Why not the crate's `SimpleNodeManager`: its write and method callbacks are not told
//! which user made the request, and every approval must name its operator. The rest
//! (browse, read, subscriptions, access checks) is the crate's in-memory manager.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use async_trait::async_trait;
use opcua::server::address_space::{
    AccessLevel, AddressSpace, MethodBuilder, NodeType, ObjectBuilder, VariableBuilder,
};
use opcua::server::diagnostics::NamespaceMetadata;
use opcua::server::node_manager::memory::{
    InMemoryNodeManagerImpl, InMemoryNodeManagerImplBuilder,
};
use opcua::server::node_manager::{MethodCall, RequestContext, ServerContext, WriteNode};
use opcua::server::SubscriptionCache;
use opcua::sync::RwLock;
use opcua::types::{
    AttributeId, DataTypeId, DataValue, NodeId, ObjectId, QualifiedName, StatusCode,
    TimestampsToReturn, Variant,
};

use crate::heartbeat::Heartbeat;
use crate::model::{self, Ty, METHODS, ROOT, VARIABLES};
use crate::value::{initial, Value};
use crate::Handler;

fn data_type(t: Ty) -> DataTypeId {
    match t {
        Ty::Double => DataTypeId::Double,
        Ty::UInt32 => DataTypeId::UInt32,
        Ty::UInt64 => DataTypeId::UInt64,
        Ty::Int64 => DataTypeId::Int64,
        Ty::Boolean => DataTypeId::Boolean,
        Ty::String => DataTypeId::String,
    }
}

/// Builds [`Nodes`] in the server.
pub struct NodesBuilder {
    pub(crate) handler: Arc<dyn Handler>,
    pub(crate) heartbeat: Arc<Heartbeat>,
}

impl InMemoryNodeManagerImplBuilder for NodesBuilder {
    type Impl = Nodes;

    fn build(self, context: ServerContext, address_space: &mut AddressSpace) -> Nodes {
        let ns = context
            .type_tree
            .write()
            .namespaces_mut()
            .add_namespace(model::NAMESPACE);
        address_space.add_namespace(model::NAMESPACE, ns);
        Nodes {
            ns,
            handler: self.handler,
            heartbeat: self.heartbeat,
            refusals: AtomicU64::new(0),
            subscriptions: context.subscriptions.clone(),
        }
    }
}

/// The node manager.
pub struct Nodes {
    ns: u16,
    handler: Arc<dyn Handler>,
    heartbeat: Arc<Heartbeat>,
    refusals: AtomicU64,
    subscriptions: Arc<SubscriptionCache>,
}

impl Nodes {
    /// The node id of `folder.name`.
    pub fn var_id(&self, folder: &str, name: &str) -> NodeId {
        NodeId::new(self.ns, format!("{ROOT}.{folder}.{name}"))
    }

    fn method_id(&self, name: &str) -> NodeId {
        NodeId::new(self.ns, format!("{ROOT}.{name}"))
    }

    /// A browse name in cutmap's namespace.
    fn name(&self, name: &str) -> QualifiedName {
        QualifiedName::new(self.ns, name)
    }

    fn build_model(&self, space: &mut AddressSpace) {
        let root = NodeId::new(self.ns, ROOT);
        ObjectBuilder::new(&root, self.name(ROOT), ROOT)
            .organized_by(ObjectId::ObjectsFolder)
            .description(
                "cutmap live: the roadway's as-built state, the re-cut plan and its release",
            )
            .insert(space);
        for folder in model::folders() {
            let id = NodeId::new(self.ns, format!("{ROOT}.{folder}"));
            ObjectBuilder::new(&id, self.name(folder), folder)
                .is_folder()
                .organized_by(root.clone())
                .insert(space);
        }
        for v in VARIABLES {
            let parent = NodeId::new(self.ns, format!("{ROOT}.{}", v.folder));
            let level = if v.input {
                AccessLevel::CURRENT_READ | AccessLevel::CURRENT_WRITE
            } else {
                AccessLevel::CURRENT_READ
            };
            let mut b =
                VariableBuilder::new(&self.var_id(v.folder, v.name), self.name(v.name), v.name)
                    .description(v.doc)
                    .data_type(data_type(v.ty))
                    .value(initial(v))
                    .access_level(level)
                    .user_access_level(level)
                    .component_of(parent);
            if v.array {
                b = b.value_rank(1).array_dimensions(&[0]);
            } else {
                b = b.value_rank(-1);
            }
            b.insert(space);
        }
        for m in METHODS {
            let id = self.method_id(m.name);
            let mut b = MethodBuilder::new(&id, self.name(m.name), m.name)
                .description(m.doc)
                .component_of(root.clone())
                .executable(true)
                .user_executable(true);
            if !m.inputs.is_empty() {
                let args: Vec<_> = m
                    .inputs
                    .iter()
                    .map(|(n, t)| (*n, data_type(*t)).into())
                    .collect();
                b = b.input_args(
                    space,
                    &NodeId::new(self.ns, format!("{ROOT}.{}.In", m.name)),
                    &args,
                );
            }
            b = b.output_args(
                space,
                &NodeId::new(self.ns, format!("{ROOT}.{}.Out", m.name)),
                &[("Result", DataTypeId::String).into()],
            );
            b.insert(space);
        }
    }

    /// Sets values and tells the subscriptions.
    pub(crate) fn apply(&self, space: &mut AddressSpace, updates: &[(NodeId, Variant)]) {
        let mut changed = Vec::with_capacity(updates.len());
        for (id, v) in updates {
            if let Some(NodeType::Variable(var)) = space.find_mut(id) {
                var.set_data_value(DataValue::new_now(v.clone()));
                changed.push((id, AttributeId::Value));
            }
        }
        self.notify(space, changed.into_iter());
    }

    /// Every variable of the model, for [`Nodes::resample`].
    pub(crate) fn variable_ids(&self) -> Vec<NodeId> {
        VARIABLES
            .iter()
            .map(|v| self.var_id(v.folder, v.name))
            .collect()
    }

    /// Samples `ids` again (their values unchanged), so that a change a subscription held
    /// back reaches it.
    ///
    /// Why: a monitored item with a sampling interval above 0 (asyncua's default is 50 ms)
    /// holds a change that comes within the interval of the one before until its time is
    /// due. async-opcua 0.19 ticks an item only while it is in the subscription's set of
    /// notified items, and a tick before the held change is due takes it out of that set
    /// (`subscription.rs`, `tick_monitored_items`): the change then waited for the next
    /// one, and the queue of one dropped it. A plan's phase that went `approved` → `sent`
    /// within 50 ms showed `approved` to such a client until the heartbeat withdrew the
    /// plan. Each sample puts an item holding a change back in the set, so it goes out on
    /// the first tick after it is due; an unchanged value sends nothing.
    pub(crate) fn resample(&self, space: &AddressSpace, ids: &[NodeId]) {
        self.notify(space, ids.iter().map(|id| (id, AttributeId::Value)));
    }

    fn notify<'a>(
        &self,
        space: &AddressSpace,
        ids: impl Iterator<Item = (&'a NodeId, AttributeId)>,
    ) {
        self.subscriptions
            .maybe_notify(ids, |id, attribute, range, encoding| {
                space.find(id)?.as_node().get_attribute(
                    TimestampsToReturn::Both,
                    attribute,
                    range,
                    encoding,
                )
            });
    }

    fn refusal(&self, who: &str, what: &str, why: &str) -> Vec<(NodeId, Variant)> {
        let n = self.refusals.fetch_add(1, Ordering::Relaxed) + 1;
        tracing::warn!(target: "cutmap::opcua", "refused {what} from {who:?}: {why}");
        vec![
            (
                self.var_id("Faults", "LastRefusal"),
                Variant::from(format!("{what} from {who}: {why}")),
            ),
            (self.var_id("Faults", "Refusals"), Variant::UInt64(n)),
        ]
    }

    /// A controller's write: the value to keep and what follows from it, or a refusal.
    fn input(
        &self,
        who: &str,
        folder: &str,
        name: &str,
        data: &DataValue,
    ) -> Result<Vec<(NodeId, Variant)>, (StatusCode, String)> {
        let Some(value) = data.value.as_ref() else {
            return Err((StatusCode::BadTypeMismatch, "no value".into()));
        };
        // A reading the PLC itself marks bad (a failed sensor) is not the machine's state.
        if let Some(st) = data.status.filter(|s| !s.is_good()) {
            return Err((
                StatusCode::BadOutOfRange,
                format!("the value's own status is {st}: only good readings are taken"),
            ));
        }
        match (folder, name) {
            ("Controller", "Strokes_m") => {
                let s = doubles(value).ok_or_else(|| {
                    (
                        StatusCode::BadTypeMismatch,
                        format!("expected Double[4] [slew_left, slew_right, lift, telescopic] (m), found {value:?}"),
                    )
                })?;
                let s: [f64; 4] = s.try_into().map_err(|s: Vec<f64>| {
                    (
                        StatusCode::BadOutOfRange,
                        format!("expected 4 strokes [slew_left, slew_right, lift, telescopic], found {}", s.len()),
                    )
                })?;
                let boom = self
                    .handler
                    .strokes(who, s)
                    .map_err(|why| (StatusCode::BadOutOfRange, why))?;
                let mut out = vec![
                    (self.var_id(folder, name), value.clone()),
                    (self.var_id("Boom", "Valid"), Variant::Boolean(true)),
                ];
                for (n, v) in [
                    ("Theta1_deg", Value::Double(boom.theta1_deg)),
                    ("Theta2_deg", Value::Double(boom.theta2_deg)),
                    ("Extension_m", Value::Double(boom.extension_m)),
                    ("HeadPosition_m", Value::Doubles(boom.head_m.to_vec())),
                    ("StrokesAgeMs", Value::Double(0.0)),
                ] {
                    out.push((self.var_id("Boom", n), v.variant()));
                }
                Ok(out)
            }
            ("Controller", "Pose") => {
                let p = doubles(value).ok_or_else(|| {
                    (
                        StatusCode::BadTypeMismatch,
                        format!(
                            "expected Double[6] [x, y, z, angle1, angle2, angle3], found {value:?}"
                        ),
                    )
                })?;
                let p: [f64; 6] = p.try_into().map_err(|p: Vec<f64>| {
                    (
                        StatusCode::BadOutOfRange,
                        format!(
                            "expected 6 values [x, y, z, angle1, angle2, angle3], found {}",
                            p.len()
                        ),
                    )
                })?;
                let stamp = data
                    .source_timestamp
                    .unwrap_or_else(opcua::types::DateTime::now)
                    .as_chrono()
                    .timestamp_nanos_opt()
                    .ok_or((
                        StatusCode::BadOutOfRange,
                        "a source timestamp beyond 2262".to_string(),
                    ))?;
                self.handler
                    .pose(who, p, stamp)
                    .map_err(|why| (StatusCode::BadOutOfRange, why))?;
                Ok(vec![(self.var_id(folder, name), value.clone())])
            }
            ("Controller", "Heartbeat") => match value {
                Variant::UInt32(n) => {
                    self.heartbeat.beat(*n);
                    Ok(vec![(self.var_id(folder, name), value.clone())])
                }
                other => Err((
                    StatusCode::BadTypeMismatch,
                    format!("expected UInt32, found {other:?}"),
                )),
            },
            _ => Err((StatusCode::BadNotWritable, "not an input".into())),
        }
    }

    fn call_one(
        &self,
        who: &str,
        name: &str,
        args: &[Variant],
    ) -> Result<String, (StatusCode, String)> {
        let invalid = |why: String| (StatusCode::BadInvalidState, why);
        let u64_at = |i: usize, what: &str| match args.get(i) {
            Some(Variant::UInt64(n)) => Ok(*n),
            other => Err((
                StatusCode::BadInvalidArgument,
                format!("{what}: expected UInt64, found {other:?}"),
            )),
        };
        let u32_at = |i: usize, what: &str| match args.get(i) {
            Some(Variant::UInt32(n)) => Ok(*n),
            other => Err((
                StatusCode::BadInvalidArgument,
                format!("{what}: expected UInt32, found {other:?}"),
            )),
        };
        match name {
            "RequestPlan" => self.handler.request_plan(who).map_err(invalid),
            "ApprovePlan" => {
                let id = u64_at(0, "PlanId")?;
                self.handler.approve(who, id).map_err(invalid)
            }
            "AcknowledgeSetpoint" => {
                let (id, k) = (u64_at(0, "PlanId")?, u32_at(1, "Index")?);
                self.handler.acknowledge(who, id, k).map_err(invalid)
            }
            "Abort" => self.handler.abort(who).map_err(invalid),
            _ => Err((StatusCode::BadMethodInvalid, "no such method".into())),
        }
    }
}

/// A one-dimensional array of Doubles (a matrix is not four strokes).
fn doubles(v: &Variant) -> Option<Vec<f64>> {
    match v {
        Variant::Array(a) if a.dimensions.as_ref().is_none_or(|d| d.len() <= 1) => a
            .values
            .iter()
            .map(|x| match x {
                Variant::Double(d) => Some(*d),
                _ => None,
            })
            .collect(),
        _ => None,
    }
}

fn who(context: &RequestContext) -> String {
    if context.token.is_anonymous() {
        "anonymous".into()
    } else {
        context.token.0.clone()
    }
}

#[async_trait]
impl InMemoryNodeManagerImpl for Nodes {
    async fn init(&self, address_space: &mut AddressSpace, _context: ServerContext) {
        self.build_model(address_space);
    }

    fn name(&self) -> &str {
        "cutmap"
    }

    fn namespaces(&self) -> Vec<NamespaceMetadata> {
        vec![NamespaceMetadata {
            namespace_uri: model::NAMESPACE.to_string(),
            namespace_index: self.ns,
            ..Default::default()
        }]
    }

    async fn write(
        &self,
        context: &RequestContext,
        address_space: &RwLock<AddressSpace>,
        nodes_to_write: &mut [&mut WriteNode],
    ) -> Result<(), StatusCode> {
        let who = who(context);
        let mut space = address_space.write();
        let type_tree = context.type_tree.read();
        let mut updates = Vec::new();
        for w in nodes_to_write.iter_mut() {
            let id = w.value().node_id.clone();
            let name = id.to_string();
            if let Err(e) = space.validate_node_write(context, w.value(), &*type_tree) {
                updates.extend(self.refusal(&who, &format!("write of {name}"), &format!("{e}")));
                w.set_status(e);
                continue;
            }
            if w.value().attribute_id != AttributeId::Value || w.value().index_range.has_range() {
                updates.extend(self.refusal(
                    &who,
                    &format!("write of {name}"),
                    "only whole values are written",
                ));
                w.set_status(StatusCode::BadWriteNotSupported);
                continue;
            }
            let var = VARIABLES
                .iter()
                .find(|v| self.var_id(v.folder, v.name) == id && v.input);
            let Some(var) = var else {
                w.set_status(StatusCode::BadNotWritable);
                continue;
            };
            match self.input(&who, var.folder, var.name, &w.value().value) {
                Ok(u) => {
                    updates.extend(u);
                    w.set_status(StatusCode::Good);
                }
                Err((code, why)) => {
                    updates.extend(self.refusal(
                        &who,
                        &format!("write of {}.{}", var.folder, var.name),
                        &why,
                    ));
                    if var.name == "Strokes_m" {
                        // The boom's state is unknown until good strokes come again.
                        updates.push((self.var_id("Boom", "Valid"), Variant::Boolean(false)));
                    }
                    w.set_status(code);
                }
            }
        }
        drop(type_tree);
        self.apply(&mut space, &updates);
        Ok(())
    }

    async fn call(
        &self,
        context: &RequestContext,
        address_space: &RwLock<AddressSpace>,
        methods_to_call: &mut [&mut &mut MethodCall],
    ) -> Result<(), StatusCode> {
        let who = who(context);
        let mut updates = Vec::new();
        for m in methods_to_call.iter_mut() {
            let Some(spec) = METHODS
                .iter()
                .find(|x| self.method_id(x.name) == *m.method_id())
            else {
                m.set_status(StatusCode::BadMethodInvalid);
                continue;
            };
            match self.call_one(&who, spec.name, m.arguments()) {
                Ok(msg) => {
                    tracing::info!(target: "cutmap::opcua", "{} by {who:?}: {msg}", spec.name);
                    m.set_outputs(vec![Variant::from(msg)]);
                    m.set_status(StatusCode::Good);
                }
                Err((code, why)) => {
                    updates.extend(self.refusal(&who, spec.name, &why));
                    m.set_status(code);
                }
            }
        }
        if !updates.is_empty() {
            self.apply(&mut address_space.write(), &updates);
        }
        Ok(())
    }
}
