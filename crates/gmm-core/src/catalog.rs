//! Many objects' planners behind one name lookup: a lab's catalogue of grasp models.
//!
//! A [`CatalogPlanner`] holds one [`Planner`] per object name, all of one hand (the same
//! outputs and fingertips), and plans `(hand pose, object name, object pose)`. The name costs
//! one hash lookup; the plan is the object's own planner's, bit for bit, with that planner's
//! [`Workspace`] from a [`CatalogWorkspace`] created once. [`CatalogPlanner::load`] reads the
//! model files on rayon's thread pool.
//!
//! ```
//! use gmm_core::catalog::{CatalogPlanner, CatalogWorkspace};
//! use gmm_core::{synthetic, OrientationEncoding, Planner};
//!
//! let planner = |seed| Planner::new(synthetic::random_pose_model(8, OrientationEncoding::Rot6, 2, seed));
//! let catalog = CatalogPlanner::new(vec![("mug".into(), planner(1)?), ("drill".into(), planner(2)?)])?;
//! let mut ws = CatalogWorkspace::new(&catalog); // once, outside the control loop
//! let hand = [0.1, 0.0, 0.2, 0.0, 0.0, 0.0, 1.0];
//! let object = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0];
//! let grasp = catalog.plan(&hand, "drill", &object, &mut ws)?;
//! println!("{:?} joints {:?}", grasp.hand_pose, ws.joints());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Arc;

use rayon::prelude::*;

use crate::error::CatalogError;
use crate::model::GmmModel;
use crate::planner::{Grasp, Planner, PlannerConfig, Workspace};

/// Planners keyed by object name, all of one hand.
#[derive(Debug, Clone)]
pub struct CatalogPlanner {
    names: Vec<String>,
    index: HashMap<String, usize>,
    planners: Vec<Arc<Planner>>,
}

/// One [`Workspace`] per planner of a catalogue: create it once per thread with
/// [`CatalogWorkspace::new`]; planning then allocates nothing.
#[derive(Debug, Clone)]
pub struct CatalogWorkspace {
    workspaces: Vec<Workspace>,
    last: usize,
}

impl CatalogWorkspace {
    /// Scratch memory for every planner of `catalog`, made on rayon's thread pool (each
    /// workspace warms up its collision solver: 0.1 s for 1,000 objects on one core).
    pub fn new(catalog: &CatalogPlanner) -> Self {
        Self {
            workspaces: catalog.planners.par_iter().map(|p| Workspace::new(p)).collect(),
            last: 0,
        }
    }

    /// The workspace of the last plan (its joints, covariance and fingertip distances).
    #[inline]
    pub fn last(&self) -> &Workspace {
        &self.workspaces[self.last]
    }

    /// Predicted joints of the last plan ([`Workspace::joints`]).
    #[inline]
    pub fn joints(&self) -> &[f64] {
        self.last().joints()
    }
}

impl CatalogPlanner {
    /// A catalogue of `(object name, planner)` entries, in that order.
    ///
    /// Errors: [`CatalogError::Empty`] for no entries; [`CatalogError::Name`] for an empty or
    /// repeated name; [`CatalogError::Mixed`] when a planner's number of outputs or fingertips
    /// differs from the first's (a catalogue is one hand's).
    pub fn new(entries: Vec<(String, Planner)>) -> Result<Self, CatalogError> {
        Self::from_shared(entries.into_iter().map(|(n, p)| (n, Arc::new(p))).collect())
    }

    /// [`new`](Self::new) for planners already shared (a binding's, or another catalogue's).
    pub fn from_shared(entries: Vec<(String, Arc<Planner>)>) -> Result<Self, CatalogError> {
        let Some((_, first)) = entries.first() else {
            return Err(CatalogError::Empty);
        };
        let shape = |p: &Planner| {
            (
                p.n_outputs(),
                p.geometry().map_or(0, |g| g.fingertip_names().len()),
            )
        };
        let expected = shape(first);
        let mut index = HashMap::with_capacity(entries.len());
        let (mut names, mut planners) = (
            Vec::with_capacity(entries.len()),
            Vec::with_capacity(entries.len()),
        );
        for (i, (name, planner)) in entries.into_iter().enumerate() {
            if name.is_empty() {
                return Err(CatalogError::Name {
                    name,
                    reason: "is empty",
                });
            }
            if index.insert(name.clone(), i).is_some() {
                return Err(CatalogError::Name {
                    name,
                    reason: "appears twice",
                });
            }
            let found = shape(&planner);
            if found != expected {
                return Err(CatalogError::Mixed {
                    name,
                    expected,
                    found,
                });
            }
            names.push(name);
            planners.push(planner);
        }
        Ok(Self {
            names,
            index,
            planners,
        })
    }

    /// Loads `(object name, model file)` entries on rayon's thread pool and builds each planner
    /// with `config` (`None`: each model's own, [`Planner::new`]).
    ///
    /// Errors: [`CatalogError::Load`] naming the first entry (in order) whose file cannot be
    /// read or planned with; otherwise as [`new`](Self::new).
    pub fn load(entries: &[(String, PathBuf)], config: Option<PlannerConfig>) -> Result<Self, CatalogError> {
        let planners: Vec<Result<Planner, CatalogError>> = entries
            .par_iter()
            .map(|(name, path)| {
                let fail = |unreadable: bool, reason: String| CatalogError::Load {
                    name: name.clone(),
                    path: path.clone(),
                    unreadable,
                    reason,
                };
                let model = GmmModel::load(path)
                    .map_err(|e| fail(matches!(e, crate::ModelError::Io { .. }), e.to_string()))?;
                match config {
                    None => Planner::new(model).map_err(|e| fail(false, e.to_string())),
                    Some(c) => Planner::with_config(model, c).map_err(|e| fail(false, e.to_string())),
                }
            })
            .collect();
        let mut out = Vec::with_capacity(entries.len());
        for ((name, _), planner) in entries.iter().zip(planners) {
            out.push((name.clone(), planner?));
        }
        Self::new(out)
    }

    /// Number of objects.
    #[inline]
    pub fn len(&self) -> usize {
        self.planners.len()
    }

    /// Never true: a catalogue has at least one object.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.planners.is_empty()
    }

    /// The object names, in the catalogue's order.
    #[inline]
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// The position of object `name`, if the catalogue has it.
    #[inline]
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.index.get(name).copied()
    }

    /// The planner of the object at position `i`.
    #[inline]
    pub fn planner(&self, i: usize) -> Option<&Arc<Planner>> {
        self.planners.get(i)
    }

    /// Plans a grasp of object `name` ([`Planner::plan`] with that object's planner); the joints
    /// are in `ws.joints()`. Allocation-free.
    ///
    /// Errors: [`CatalogError::UnknownObject`] for a name the catalogue lacks;
    /// [`CatalogError::Query`] with the planner's [`QueryError`](crate::QueryError);
    /// [`CatalogError::Workspace`] for a workspace of another catalogue (a planner's own
    /// workspace check catches one of another object of the same size). Never panics.
    #[inline]
    pub fn plan(
        &self,
        hand_pose: &[f64],
        name: &str,
        object_pose: &[f64],
        ws: &mut CatalogWorkspace,
    ) -> Result<Grasp, CatalogError> {
        let i = self
            .index_of(name)
            .ok_or_else(|| CatalogError::UnknownObject { name: name.into() })?;
        self.plan_index(hand_pose, i, object_pose, ws)
    }

    /// [`plan`](Self::plan) by the object's position (as [`index_of`](Self::index_of) gives it).
    ///
    /// Errors: [`CatalogError::Index`] for a position past the end; otherwise as
    /// [`plan`](Self::plan).
    #[inline]
    pub fn plan_index(
        &self,
        hand_pose: &[f64],
        i: usize,
        object_pose: &[f64],
        ws: &mut CatalogWorkspace,
    ) -> Result<Grasp, CatalogError> {
        let (Some(planner), true) = (self.planners.get(i), ws.workspaces.len() == self.len()) else {
            return Err(if i >= self.len() {
                CatalogError::Index {
                    index: i,
                    len: self.len(),
                }
            } else {
                CatalogError::Workspace {
                    expected: self.len(),
                    found: ws.workspaces.len(),
                }
            });
        };
        let grasp = planner
            .plan(hand_pose, object_pose, &mut ws.workspaces[i])
            .map_err(|error| CatalogError::Query {
                name: self.names[i].clone(),
                error,
            })?;
        ws.last = i;
        Ok(grasp)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::{random_hand_poses, random_pose_model};
    use crate::OrientationEncoding;

    fn planner(seed: u64, dout: usize) -> Planner {
        Planner::new(random_pose_model(6, OrientationEncoding::Rot6, dout, seed)).unwrap()
    }

    #[test]
    fn plans_as_each_objects_own_planner() {
        let catalog =
            CatalogPlanner::new((0..5).map(|i| (format!("object{i}"), planner(i, 2))).collect()).unwrap();
        let mut ws = CatalogWorkspace::new(&catalog);
        let object = [0.0, 0.1, 0.0, 0.0, 0.0, 0.0, 1.0];
        for (r, hand) in random_hand_poses(40, 0.3, 9).iter().enumerate() {
            let i = r % 5;
            let own = planner(i as u64, 2);
            let mut own_ws = Workspace::new(&own);
            let expect = own.plan(hand, &object, &mut own_ws).unwrap();
            let name = format!("object{i}");
            assert_eq!(catalog.plan(hand, &name, &object, &mut ws).unwrap(), expect);
            assert_eq!(ws.joints(), own_ws.joints());
            assert_eq!(catalog.index_of(&name), Some(i));
        }
    }

    #[test]
    fn a_batch_plans_each_row_as_a_single_call() {
        use crate::batch::{plan_catalog_batch, GraspBatch};
        use crate::BatchError;
        let catalog =
            CatalogPlanner::new((0..3).map(|i| (format!("object{i}"), planner(i, 2))).collect()).unwrap();
        let hands: Vec<f64> = random_hand_poses(2100, 0.3, 4).concat();
        let objects: Vec<usize> = (0..2100).map(|i| (i * 7) % 3).collect();
        let object = [0.0, 0.1, 0.0, 0.0, 0.0, 0.0, 1.0];
        let mut out = GraspBatch::new();
        plan_catalog_batch(&catalog, &objects, &hands, &object, &mut out).unwrap();
        let mut ws = CatalogWorkspace::new(&catalog);
        for (i, &c) in objects.iter().enumerate() {
            let g = catalog
                .plan_index(&hands[i * 7..(i + 1) * 7], c, &object, &mut ws)
                .unwrap();
            assert_eq!(out.grasps()[i], g);
            assert_eq!(out.joints_of(i).unwrap(), ws.joints());
        }
        let e = plan_catalog_batch(&catalog, &objects[1..], &hands, &object, &mut out).unwrap_err();
        assert!(
            matches!(
                e,
                BatchError::Objects {
                    expected: 2100,
                    found: 2099
                }
            ) && out.is_empty()
        );
        let mut far = objects.clone();
        far[17] = 3;
        let e = plan_catalog_batch(&catalog, &far, &hands, &object, &mut out).unwrap_err();
        assert!(matches!(
            e,
            BatchError::ObjectIndex {
                row: 17,
                index: 3,
                len: 3
            }
        ));
        let mut bad = hands.clone();
        bad[1500 * 7 + 6] = 3.0;
        let e = plan_catalog_batch(&catalog, &objects, &bad, &object, &mut out).unwrap_err();
        assert!(matches!(e, BatchError::Row { row: 1500, .. }) && out.is_empty());
    }

    #[test]
    fn bad_catalogues_and_names_are_errors() {
        assert!(matches!(CatalogPlanner::new(vec![]), Err(CatalogError::Empty)));
        let twice = vec![("a".into(), planner(1, 2)), ("a".into(), planner(2, 2))];
        assert!(matches!(
            CatalogPlanner::new(twice),
            Err(CatalogError::Name { .. })
        ));
        let empty = vec![("".into(), planner(1, 2))];
        assert!(matches!(
            CatalogPlanner::new(empty),
            Err(CatalogError::Name { .. })
        ));
        let mixed = vec![("a".into(), planner(1, 2)), ("b".into(), planner(2, 3))];
        let e = CatalogPlanner::new(mixed).unwrap_err();
        assert!(e.to_string().contains("`b`"), "{e}");
        let catalog = CatalogPlanner::new(vec![("a".into(), planner(1, 2))]).unwrap();
        let mut ws = CatalogWorkspace::new(&catalog);
        let p = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0];
        let e = catalog.plan(&p, "b", &p, &mut ws).unwrap_err();
        assert!(matches!(e, CatalogError::UnknownObject { .. }) && e.to_string().contains("`b`"));
        assert!(matches!(
            catalog.plan_index(&p, 3, &p, &mut ws),
            Err(CatalogError::Index { .. })
        ));
        let bad = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 2.0];
        let e = catalog.plan(&bad, "a", &p, &mut ws).unwrap_err();
        assert!(
            matches!(e, CatalogError::Query { .. }) && e.to_string().contains("`a`"),
            "{e}"
        );
        let other =
            CatalogPlanner::new(vec![("a".into(), planner(1, 2)), ("b".into(), planner(2, 2))]).unwrap();
        assert!(matches!(
            other.plan(&p, "a", &p, &mut ws),
            Err(CatalogError::Workspace { .. })
        ));
    }

    #[test]
    fn load_reads_the_files_and_names_the_first_bad_one() {
        let dir = std::env::temp_dir().join(format!("gmm-catalog-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut entries = vec![];
        for i in 0..4u64 {
            let path = dir.join(format!("m{i}.json"));
            random_pose_model(6, OrientationEncoding::Rot6, 2, i)
                .save(&path)
                .unwrap();
            entries.push((format!("object{i}"), path));
        }
        let catalog = CatalogPlanner::load(&entries, None).unwrap();
        assert_eq!(catalog.names(), ["object0", "object1", "object2", "object3"]);
        entries.push(("missing".into(), dir.join("none.json")));
        let e = CatalogPlanner::load(&entries, None).unwrap_err();
        assert!(
            matches!(e, CatalogError::Load { .. }) && e.to_string().contains("`missing`"),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
