//! BVH skeletal animation. PLACEHOLDER: being written.
