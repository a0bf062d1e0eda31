//! The world: flight bounds and axis-aligned blocks, with validation whose errors name
//! the offending part (`bounds.extents`, `blocks[3].extents`, …).

use super::geometry::Aabb;

/// Most blocks a world may hold.
pub const MAX_BLOCKS: usize = 10_000;
/// Largest absolute coordinate of any extent, in metres (10 km).
pub const MAX_EXTENT_M: f64 = 10_000.0;

/// An axis-aligned obstacle box; it may touch or cross the bounds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Block {
    /// The box in metres.
    pub aabb: Aabb,
    /// Display colour `[r, g, b]`, each from 0 to 1, when the map gives one.
    pub color: Option<[f64; 3]>,
}

/// A flight space: the bounds every point of a flight must stay inside, and the
/// blocks it must stay clear of.
#[derive(Clone, Debug, PartialEq)]
pub struct World {
    /// The box the vehicle must stay in.
    pub bounds: Aabb,
    /// The obstacles.
    pub blocks: Vec<Block>,
}

/// Which part of a world an error is about.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Part {
    /// The bounds.
    Bounds,
    /// `blocks[i]`.
    Block(usize),
}

impl Part {
    /// The JSON-style path of the part's extents, e.g. `blocks[1].extents`.
    pub fn extents_field(&self) -> String {
        match self {
            Part::Bounds => "bounds.extents".to_string(),
            Part::Block(i) => format!("blocks[{i}].extents"),
        }
    }
}

const AXES: [char; 3] = ['x', 'y', 'z'];

/// Why a world is invalid. [`WorldError::field`] names the offending input relative to
/// the world document (a caller nesting it prefixes e.g. `world.`).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum WorldError {
    /// An extent is NaN or infinite.
    #[error("{} must contain only finite numbers", part.extents_field())]
    NonFinite {
        /// The part.
        part: Part,
    },
    /// An extent lies beyond ±[`MAX_EXTENT_M`].
    #[error("{} must lie within ±{MAX_EXTENT_M} m, got {value}", part.extents_field())]
    OutOfRange {
        /// The part.
        part: Part,
        /// The offending coordinate in metres.
        value: f64,
    },
    /// On some axis the minimum exceeds the maximum.
    #[error(
        "{}: the {} minimum {min} exceeds the maximum {max}",
        part.extents_field(),
        AXES[*axis]
    )]
    Inverted {
        /// The part.
        part: Part,
        /// 0 = x, 1 = y, 2 = z.
        axis: usize,
        /// The minimum in metres.
        min: f64,
        /// The maximum in metres.
        max: f64,
    },
    /// The bounds are flat on some axis (zero volume).
    #[error(
        "bounds.extents must enclose a positive volume, but the {} extent is empty ({min} to {max})",
        AXES[*axis]
    )]
    EmptyBounds {
        /// 0 = x, 1 = y, 2 = z.
        axis: usize,
        /// The minimum in metres.
        min: f64,
        /// The maximum in metres.
        max: f64,
    },
    /// More than [`MAX_BLOCKS`] blocks.
    #[error("blocks may hold at most {MAX_BLOCKS} blocks, got {count}")]
    TooManyBlocks {
        /// Number of blocks given.
        count: usize,
    },
    /// A colour component is not a number from 0 to 1.
    #[error("blocks[{index}].color must hold three numbers from 0 to 1")]
    InvalidColor {
        /// Index of the block.
        index: usize,
    },
}

impl WorldError {
    /// The JSON-style path of the offending input, e.g. `blocks[1].extents`.
    pub fn field(&self) -> String {
        match self {
            WorldError::NonFinite { part }
            | WorldError::OutOfRange { part, .. }
            | WorldError::Inverted { part, .. } => part.extents_field(),
            WorldError::EmptyBounds { .. } => Part::Bounds.extents_field(),
            WorldError::TooManyBlocks { .. } => "blocks".to_string(),
            WorldError::InvalidColor { index } => format!("blocks[{index}].color"),
        }
    }
}

fn check_box(part: Part, b: &Aabb) -> Result<(), WorldError> {
    let e = b.extents();
    if e.iter().any(|v| !v.is_finite()) {
        return Err(WorldError::NonFinite { part });
    }
    if let Some(&value) = e.iter().find(|v| v.abs() > MAX_EXTENT_M) {
        return Err(WorldError::OutOfRange { part, value });
    }
    for axis in 0..3 {
        let (min, max) = (b.min[axis], b.max[axis]);
        if min > max {
            return Err(WorldError::Inverted {
                part,
                axis,
                min,
                max,
            });
        }
    }
    Ok(())
}

impl World {
    /// A validated world (see [`World::validate`]).
    pub fn new(bounds: Aabb, blocks: Vec<Block>) -> Result<World, WorldError> {
        let w = World { bounds, blocks };
        w.validate()?;
        Ok(w)
    }

    /// Checks, in this order: at most [`MAX_BLOCKS`] blocks; the bounds finite, within
    /// ±[`MAX_EXTENT_M`], not inverted and of positive volume; every block finite,
    /// within range and not inverted (a flat block is allowed), and its colour, if
    /// any, in `[0, 1]`. The first problem found is returned.
    pub fn validate(&self) -> Result<(), WorldError> {
        if self.blocks.len() > MAX_BLOCKS {
            return Err(WorldError::TooManyBlocks {
                count: self.blocks.len(),
            });
        }
        check_box(Part::Bounds, &self.bounds)?;
        for axis in 0..3 {
            let (min, max) = (self.bounds.min[axis], self.bounds.max[axis]);
            if min >= max {
                return Err(WorldError::EmptyBounds { axis, min, max });
            }
        }
        for (index, block) in self.blocks.iter().enumerate() {
            check_box(Part::Block(index), &block.aabb)?;
            if let Some(c) = block.color
                && !c.iter().all(|v| (0.0..=1.0).contains(v))
            {
                return Err(WorldError::InvalidColor { index });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Vec3;

    fn block(e: [f64; 6]) -> Block {
        Block {
            aabb: Aabb::from_extents(e),
            color: None,
        }
    }

    fn bounds() -> Aabb {
        Aabb::from_extents([0.0, 10.0, 0.0, 5.0, 0.0, 3.0])
    }

    #[test]
    fn a_valid_world_passes_and_blocks_may_cross_the_bounds() {
        let w = World::new(
            bounds(),
            vec![
                block([1.0, 2.0, 1.0, 2.0, 0.0, 3.0]),
                block([9.0, 12.0, -1.0, 6.0, 0.0, 1.0]),
                block([4.0, 4.0, 0.0, 5.0, 0.0, 3.0]),
            ],
        );
        assert!(w.is_ok(), "{w:?}");
    }

    #[test]
    fn an_inverted_block_names_its_index_and_axis() {
        let err = World::new(
            bounds(),
            vec![
                block([1.0, 2.0, 1.0, 2.0, 0.0, 3.0]),
                block([1.0, 2.0, 3.0, 2.5, 0.0, 3.0]),
            ],
        )
        .unwrap_err();
        assert_eq!(
            err,
            WorldError::Inverted {
                part: Part::Block(1),
                axis: 1,
                min: 3.0,
                max: 2.5
            }
        );
        assert_eq!(err.field(), "blocks[1].extents");
        assert!(
            err.to_string()
                .contains("y minimum 3 exceeds the maximum 2.5")
        );
    }

    #[test]
    fn bounds_need_positive_volume_and_order() {
        let flat = Aabb::from_extents([0.0, 10.0, 0.0, 5.0, 1.0, 1.0]);
        let err = World::new(flat, vec![]).unwrap_err();
        assert!(matches!(err, WorldError::EmptyBounds { axis: 2, .. }));
        assert_eq!(err.field(), "bounds.extents");
        let inverted = Aabb::from_extents([10.0, 0.0, 0.0, 5.0, 0.0, 3.0]);
        let err = World::new(inverted, vec![]).unwrap_err();
        assert!(matches!(
            err,
            WorldError::Inverted {
                part: Part::Bounds,
                axis: 0,
                ..
            }
        ));
    }

    #[test]
    fn limits_on_range_count_finiteness_and_colour() {
        let far = block([0.0, 1.0, 0.0, 1.0, 0.0, 10_000.5]);
        let err = World::new(bounds(), vec![far]).unwrap_err();
        assert_eq!(
            err,
            WorldError::OutOfRange {
                part: Part::Block(0),
                value: 10_000.5
            }
        );
        let edge = block([-10_000.0, 1.0, 0.0, 1.0, 0.0, 10_000.0]);
        assert!(World::new(bounds(), vec![edge]).is_ok());

        let nan = block([0.0, f64::NAN, 0.0, 1.0, 0.0, 1.0]);
        let err = World::new(bounds(), vec![block([0.0; 6]), nan]).unwrap_err();
        assert_eq!(err.field(), "blocks[1].extents");

        let many = vec![block([0.0, 1.0, 0.0, 1.0, 0.0, 1.0]); MAX_BLOCKS + 1];
        let err = World::new(bounds(), many).unwrap_err();
        assert_eq!(
            err,
            WorldError::TooManyBlocks {
                count: MAX_BLOCKS + 1
            }
        );
        let exactly = vec![block([0.0, 1.0, 0.0, 1.0, 0.0, 1.0]); MAX_BLOCKS];
        assert!(World::new(bounds(), exactly).is_ok());

        let mut b = block([0.0, 1.0, 0.0, 1.0, 0.0, 1.0]);
        b.color = Some([0.2, 1.2, 0.0]);
        let err = World::new(bounds(), vec![b]).unwrap_err();
        assert_eq!(err.field(), "blocks[0].color");
        b.color = Some([0.0, 1.0, 0.5]);
        assert!(World::new(bounds(), vec![b]).is_ok());
        assert_eq!(b.aabb.centre(), Vec3::new(0.5, 0.5, 0.5));
    }
}
