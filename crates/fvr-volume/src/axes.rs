//! Reduction of a file's N axes to the three spatial axes of a volume.

use std::path::Path;

use crate::VolumeError;

/// What a file says about one of its axes.
#[derive(Clone, Debug)]
pub(crate) enum Geom {
    /// A world step vector (spacing included).
    Vector([f64; 3]),
    /// Only a spacing: the axis runs along the next free world axis (negative = reversed).
    Spacing(f64),
    /// Not a spatial axis (NRRD `none` direction or non-spatial kind, 4th+ NIfTI/MetaImage axis).
    NonSpatial,
}

#[derive(Clone, Debug)]
pub(crate) struct AxisSpec {
    pub size: u64,
    pub geom: Geom,
    /// How the axis is described in messages, e.g. "kind 'list'".
    pub what: String,
}

/// Three spatial axes: sizes and world step vectors (`columns[a]` is the step of index axis a).
#[derive(Clone, Debug)]
pub(crate) struct Resolved {
    pub dims: [u64; 3],
    pub columns: [[f64; 3]; 3],
}

fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// Keeps the spatial axes, drops non-spatial axes of size 1 (refusing larger ones), drops
/// size-1 spatial axes beyond three, and completes a 2-D image with a third axis of size 1
/// (direction: the cross product of the in-plane directions, spacing: the smaller in-plane
/// spacing).
pub(crate) fn resolve(path: &Path, axes: &[AxisSpec]) -> Result<Resolved, VolumeError> {
    let mut spatial: Vec<(usize, &AxisSpec)> = Vec::new();
    for (k, a) in axes.iter().enumerate() {
        match a.geom {
            Geom::NonSpatial => {
                if a.size > 1 {
                    return Err(VolumeError::format(
                        path,
                        format!(
                            "axis {k} ({}) is not spatial and has {} samples: only scalar 3-D \
                             volumes are supported (a non-spatial axis must have size 1)",
                            a.what, a.size
                        ),
                    ));
                }
            }
            _ => spatial.push((k, a)),
        }
    }
    while spatial.len() > 3 {
        match spatial.iter().rposition(|(_, a)| a.size == 1) {
            Some(p) => {
                spatial.remove(p);
            }
            None => {
                return Err(VolumeError::format(
                    path,
                    format!(
                        "{} spatial axes of size > 1: only 3-D volumes are supported",
                        spatial.len()
                    ),
                ))
            }
        }
    }
    if spatial.len() < 2 {
        return Err(VolumeError::format(
            path,
            format!(
                "only {} spatial axis: a volume needs 2 (one slice) or 3 axes",
                spatial.len()
            ),
        ));
    }
    let mut dims = [1u64; 3];
    let mut columns = [[0.0f64; 3]; 3];
    for (p, (k, a)) in spatial.iter().enumerate() {
        dims[p] = a.size;
        columns[p] = match a.geom {
            Geom::Vector(v) => {
                let n = norm(v);
                if !n.is_finite() || n == 0.0 || v.iter().any(|c| !c.is_finite()) {
                    return Err(VolumeError::format(
                        path,
                        format!("axis {k} has a zero or non-finite direction {v:?}"),
                    ));
                }
                v
            }
            Geom::Spacing(s) => {
                if !s.is_finite() || s == 0.0 {
                    return Err(VolumeError::format(
                        path,
                        format!("axis {k} has spacing {s}: spacings must be finite and non-zero"),
                    ));
                }
                let mut v = [0.0; 3];
                v[p] = s;
                v
            }
            Geom::NonSpatial => unreachable!("non-spatial axes were removed"),
        };
    }
    if spatial.len() == 2 {
        let (a, b) = (columns[0], columns[1]);
        let c = cross(a, b);
        let n = norm(c);
        if n == 0.0 || !n.is_finite() {
            return Err(VolumeError::format(
                path,
                "the two in-plane axes are parallel",
            ));
        }
        let s = norm(a).min(norm(b));
        columns[2] = [c[0] / n * s, c[1] / n * s, c[2] / n * s];
    }
    Ok(Resolved { dims, columns })
}
