//! [`Obstacles`]: a world's blocks in a bounding-volume hierarchy, for exact clearance
//! queries of points, segments and boxes that cost about `log(blocks)` each instead of
//! one test per block.

use super::geometry::{Aabb, segment_overlaps_box};
use super::map::World;
use crate::math::Vec3;

/// What a clearance or contact is measured to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Obstacle {
    /// `blocks[i]` of the world.
    Block(usize),
    /// The bounds' walls.
    Bounds,
}

/// Blocks per leaf.
const LEAF: usize = 4;
/// Traversal stack depth; a median split of at most 10 000 blocks is far shallower.
const STACK: usize = 64;

#[derive(Clone, Debug)]
struct Node {
    bbox: Aabb,
    /// Children of an interior node.
    left: u32,
    right: u32,
    /// First item (in `order`) of a leaf.
    first: u32,
    /// Items in a leaf; 0 for an interior node.
    count: u32,
}

/// The blocks and bounds of a [`World`], indexed for queries.
#[derive(Clone, Debug)]
pub struct Obstacles {
    bounds: Aabb,
    blocks: Vec<Aabb>,
    nodes: Vec<Node>,
    /// Block indices in leaf order.
    order: Vec<u32>,
}

impl Obstacles {
    /// Indexes `world` (assumed validated) in `O(n log n)`.
    pub fn new(world: &World) -> Obstacles {
        let blocks: Vec<Aabb> = world.blocks.iter().map(|b| b.aabb).collect();
        let mut order: Vec<u32> = (0..blocks.len() as u32).collect();
        let mut nodes = Vec::with_capacity(2 * blocks.len() / LEAF + 1);
        if !blocks.is_empty() {
            build(&blocks, &mut order, 0, blocks.len(), &mut nodes);
        }
        Obstacles {
            bounds: world.bounds,
            blocks,
            nodes,
            order,
        }
    }

    /// The bounds.
    pub fn bounds(&self) -> &Aabb {
        &self.bounds
    }

    /// The blocks' boxes, in the world's order.
    pub fn blocks(&self) -> &[Aabb] {
        &self.blocks
    }

    /// Visits the blocks of every leaf whose box passes `node_test`, until `visit`
    /// returns true (then returns that block).
    #[inline]
    fn walk(
        &self,
        node_test: impl Fn(&Aabb) -> bool,
        mut visit: impl FnMut(usize, &Aabb) -> bool,
    ) -> Option<usize> {
        if self.nodes.is_empty() {
            return None;
        }
        let mut stack = [0u32; STACK];
        let mut top = 1;
        while top > 0 {
            top -= 1;
            let node = &self.nodes[stack[top] as usize];
            if !node_test(&node.bbox) {
                continue;
            }
            if node.count > 0 {
                let first = node.first as usize;
                for &i in &self.order[first..first + node.count as usize] {
                    let i = i as usize;
                    if visit(i, &self.blocks[i]) {
                        return Some(i);
                    }
                }
            } else if top + 2 <= STACK {
                stack[top] = node.right;
                stack[top + 1] = node.left;
                top += 2;
            }
        }
        None
    }

    /// The first block found that the segment `a`–`b` comes closer than `margin` to.
    pub fn segment_hit(&self, a: &Vec3, b: &Vec3, margin: f64) -> Option<usize> {
        self.walk(
            |bx| segment_overlaps_box(a, b, &bx.grown(margin)),
            |_, bx| bx.segment_hits_inflated(a, b, margin),
        )
    }

    /// True when every point of the segment `a`–`b` is at least `margin` from every
    /// block and at least `margin` inside the bounds (exact).
    pub fn segment_clear(&self, a: &Vec3, b: &Vec3, margin: f64) -> bool {
        self.bounds.segment_inside_clearance(a, b) >= margin
            && self.segment_hit(a, b, margin).is_none()
    }

    /// The nearest block closer than `limit` to `p`: its distance and index.
    pub fn nearest_block(&self, p: &Vec3, limit: f64) -> Option<(f64, usize)> {
        let best = std::cell::Cell::new((limit * limit, usize::MAX));
        self.walk(
            |bx| bx.point_distance_sq(p) < best.get().0,
            |i, bx| {
                let d = bx.point_distance_sq(p);
                if d < best.get().0 {
                    best.set((d, i));
                }
                false
            },
        );
        let (d, i) = best.get();
        (i != usize::MAX).then(|| (d.sqrt(), i))
    }

    /// Clearance of `p`: the distance to the nearest block or (signed, negative
    /// outside) to the bounds' walls, whichever is smaller, and which it is.
    pub fn point_clearance(&self, p: &Vec3) -> (f64, Obstacle) {
        let walls = self.bounds.inside_clearance(p);
        match self.nearest_block(p, walls.max(0.0)) {
            Some((d, i)) if d < walls => (d, Obstacle::Block(i)),
            _ => (walls, Obstacle::Bounds),
        }
    }

    /// What a ball of radius `radius` at `p` touches (comes closer than `radius` to):
    /// the bounds' walls first, else the first block found. Cheaper than
    /// [`point_clearance`](Self::point_clearance) when nothing is near.
    pub fn contact(&self, p: &Vec3, radius: f64) -> Option<Obstacle> {
        if self.bounds.inside_clearance(p) < radius {
            return Some(Obstacle::Bounds);
        }
        let r2 = radius * radius;
        self.walk(
            |bx| bx.point_distance_sq(p) < r2,
            |_, bx| bx.point_distance_sq(p) < r2,
        )
        .map(Obstacle::Block)
    }

    /// Appends to `out` every block closer than `radius` to the box `q`.
    pub fn blocks_near(&self, q: &Aabb, radius: f64, out: &mut Vec<u32>) {
        let r2 = radius * radius;
        self.walk(
            |bx| bx.box_distance_sq(q) < r2,
            |i, bx| {
                if bx.box_distance_sq(q) < r2 {
                    out.push(i as u32);
                }
                false
            },
        );
    }
}

/// Builds the subtree over `order[offset..offset + len]` (median split on the longest
/// axis of the centres) and returns its node index.
fn build(
    blocks: &[Aabb],
    order: &mut [u32],
    offset: usize,
    len: usize,
    nodes: &mut Vec<Node>,
) -> u32 {
    let items = &mut order[offset..offset + len];
    let mut bbox = blocks[items[0] as usize];
    let mut lo = bbox.centre();
    let mut hi = lo;
    for &i in items.iter() {
        let b = &blocks[i as usize];
        bbox = bbox.union(b);
        lo = lo.inf(&b.centre());
        hi = hi.sup(&b.centre());
    }
    let me = nodes.len();
    nodes.push(Node {
        bbox,
        left: 0,
        right: 0,
        first: offset as u32,
        count: len as u32,
    });
    if len <= LEAF {
        return me as u32;
    }
    let spread = hi - lo;
    let axis = spread.imax();
    let mid = len / 2;
    items.select_nth_unstable_by(mid, |&a, &b| {
        blocks[a as usize].centre()[axis].total_cmp(&blocks[b as usize].centre()[axis])
    });
    let left = build(blocks, order, offset, mid, nodes);
    let right = build(blocks, order, offset + mid, len - mid, nodes);
    let node = &mut nodes[me];
    node.left = left;
    node.right = right;
    node.count = 0;
    me as u32
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::map::Block;
    use proptest::prelude::*;

    fn world_from(boxes: &[([f64; 3], [f64; 3])]) -> World {
        World {
            bounds: Aabb::from_extents([-5.0, 5.0, -5.0, 5.0, -5.0, 5.0]),
            blocks: boxes
                .iter()
                .map(|(lo, sz)| Block {
                    aabb: Aabb::new(Vec3::from(*lo), Vec3::from(*lo) + Vec3::from(*sz)),
                    color: None,
                })
                .collect(),
        }
    }

    fn arb_boxes() -> impl Strategy<Value = Vec<([f64; 3], [f64; 3])>> {
        prop::collection::vec(
            (
                prop::array::uniform3(-5.0f64..4.0),
                prop::array::uniform3(0.0f64..1.5),
            ),
            0..40,
        )
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(100))]

        #[test]
        fn queries_match_brute_force(
            boxes in arb_boxes(),
            a in prop::array::uniform3(-6.0f64..6.0),
            b in prop::array::uniform3(-6.0f64..6.0),
            margin in 0.01f64..1.0,
        ) {
            let w = world_from(&boxes);
            let obs = Obstacles::new(&w);
            let (a, b) = (Vec3::from(a), Vec3::from(b));
            let hits: Vec<usize> = (0..boxes.len())
                .filter(|&i| w.blocks[i].aabb.segment_distance(&a, &b) < margin)
                .collect();
            match obs.segment_hit(&a, &b, margin) {
                Some(i) => prop_assert!(hits.contains(&i)),
                None => prop_assert!(hits.is_empty(), "missed {hits:?}"),
            }
            let brute = (0..boxes.len())
                .map(|i| (w.blocks[i].aabb.point_distance(&a), i))
                .min_by(|x, y| x.0.total_cmp(&y.0));
            let near = obs.nearest_block(&a, f64::INFINITY);
            prop_assert_eq!(near.map(|n| n.0), brute.map(|n| n.0));
            let (c, what) = obs.point_clearance(&a);
            let walls = w.bounds.inside_clearance(&a);
            let expect = brute.map_or(walls, |n| n.0.min(walls));
            prop_assert_eq!(c, expect);
            if let Obstacle::Block(i) = what {
                prop_assert_eq!(w.blocks[i].aabb.point_distance(&a), c);
            }
            let touching = obs.contact(&a, margin);
            prop_assert_eq!(touching.is_some(), expect < margin);
            let q = Aabb::new(a.inf(&b), a.sup(&b));
            let mut out = Vec::new();
            obs.blocks_near(&q, margin, &mut out);
            out.sort_unstable();
            let brute_near: Vec<u32> = (0..boxes.len() as u32)
                .filter(|&i| w.blocks[i as usize].aabb.box_distance(&q) < margin)
                .collect();
            prop_assert_eq!(out, brute_near);
        }
    }

    #[test]
    fn a_segment_is_clear_only_inside_the_shrunk_bounds() {
        let obs = Obstacles::new(&world_from(&[]));
        let a = Vec3::new(0.0, 0.0, 0.0);
        assert!(obs.segment_clear(&a, &Vec3::new(4.5, 0.0, 0.0), 0.5));
        assert!(!obs.segment_clear(&a, &Vec3::new(4.6, 0.0, 0.0), 0.5));
    }
}
