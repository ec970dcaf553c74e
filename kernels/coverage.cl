// Item-buffer rasteriser for vbao-mesh (SPEC section 3), in the stages of cudaraster:
//   flag_flat_faces    -> once per mesh: faces of zero area in space cover nothing
//   rasterise_views    -> one work-item per core takes views one by one; for each view
//     project_vertices -> vertex transform and snapping to the 1/256-pixel fixed-point grid,
//   then it walks the view's faces in order, and for each
//     setup_triangle   -> oriented corners and pixel bounding box, or a rejection (degenerate
//                         faces; off-screen ones too unless sub-pixel faces are asked for)
//     solve_depth_plane-> the depth interpolant as a plane over the screen
//     one_sample       -> a box holding one pixel centre (most faces of big meshes): that
//                         sample alone, in scalar code
//     mark_tiles       -> coarse rasterisation: the TILE x TILE screen tiles the box touches
//     fine_rasterise   -> 4 x 4 pixel blocks in vector lanes, fixed-point edge functions with a
//                         top-left rule, a depth test on (depth, face) keys in the view's buffer
//     add_candidate    -> with sub-pixel faces: a face that covered no pixel centre is kept
//                         with its centroid's pixel, its depth there and its projected area
//   then, per view,
//     test_candidates  -> a kept face whose depth at its centroid's pixel centre is not behind
//                         the depth that pixel resolved (by more than a pixel's footprint) is
//                         visible: its count word holds its projected area (SUBPIXEL_FLAG set)
//     resolve_tiles    -> the marked tiles' keys become per-face pixel counts (and, when asked,
//                         the item buffer); keys and marks are left cleared for the next view
//     compact_counts   -> the view's non-zero counts in face order, counts left cleared.
// There is no binning pass: on a CPU a view's key buffer stays in cache while its faces stream
// by in mesh order, and copying every triangle into per-tile lists cost more than it saved.
// Coverage is exact integer arithmetic; depth is a plane solved in double and evaluated in float
// at pixel centres, and equal depths go to the lower face index, bit for bit on every run.

#pragma OPENCL EXTENSION cl_khr_fp64 : enable
#pragma OPENCL FP_CONTRACT OFF

#define SUBPIXEL 256            // 8 sub-pixel bits
#define HALF_PIXEL 128          // pixel centres sit at (i + 0.5) pixels
#define GUARD_BAND 524288.0     // |screen coordinate| limit in pixels: edge products fit 64 bits
#define CAMERA_STRIDE 16        // doubles per camera: eye, right, up, forward (xyz), scale, a, b
#define NO_FACE 0xFFFFFFFFu
#define SUBPIXEL_FLAG 0x80000000u  // a count word that holds twice a sub-pixel face's area
#define AREA2_CAP 0x7FFFFFFF       // in 1/65536 pixel^2, below the flag
#define EMPTY_KEY 0xFFFFFFFFFFFFFFFFul

// PoCL leaves plain inline functions out of line, and a call per face or pixel costs dearly.
#define INLINE static inline __attribute__((always_inline))

#ifndef TILE
#define TILE 8                  // edge of the tiles that resolve_tiles walks, in pixels
#endif

// Fine rasterisation covers a triangle's pixels in BLOCK x BLOCK blocks, one lane per pixel,
// in OpenCL vector types: lane i is pixel (i % BLOCK, i / BLOCK) of the block.
#define BLOCK 4
#define CONVERT(type, x) convert_##type##16(x)
#define AS(type, x) as_##type##16(x)
typedef long16 longv;
typedef ulong16 ulongv;
typedef uint16 uintv;
typedef int16 intv;
typedef float16 floatv;
#define BLOCK_X ((longv)(0, 1, 2, 3, 0, 1, 2, 3, 0, 1, 2, 3, 0, 1, 2, 3))
#define BLOCK_Y ((longv)(0, 0, 0, 0, 1, 1, 1, 1, 2, 2, 2, 2, 3, 3, 3, 3))
#define INT_BLOCK_X CONVERT(int, BLOCK_X)
#define INT_BLOCK_Y CONVERT(int, BLOCK_Y)

// Keep the nearer (smaller) key in each of four neighbouring pixels where `inside` is set.
// Vector operators only, through an 8-byte aligned vector type: PoCL calls its min, select and
// vload builtins out of line.
typedef ulong4 __attribute__((aligned(8))) unaligned_ulong4;

INLINE void update_block_row(__global ulong *row, const ulong4 candidate, const long4 inside)
{
    __global unaligned_ulong4 *keys = (__global unaligned_ulong4 *)row;
    const ulong4 old = *keys;
    *keys = (inside & (candidate < old)) ? candidate : old;
}

// status bit set when a vertex lies behind a camera or outside the guard band
#define STATUS_OUT_OF_RANGE 1

// rint() for |x| < 2^51 without PoCL's out-of-line call: adding and removing 1.5 * 2^52 leaves
// the nearest integer, ties to even, in round-to-nearest arithmetic.
INLINE int round_half_even(const double x)
{
    const double shift = 6755399441055744.0;
    return (int)((x + shift) - shift);
}

// min and max, inline (PoCL calls its min and max builtins out of line)
INLINE int smaller(const int a, const int b) { return a < b ? a : b; }
INLINE int larger(const int a, const int b) { return a > b ? a : b; }

// Project one view's vertices: fixed-point screen positions and depth interpolants, affine on
// screen and of order 1 at any camera distance: (z - a) b orthographic, (a - z) b / z
// perspective, for the camera's constants a, b. A vertex behind the camera or outside the guard
// band sets the status bit.
// A projected vertex: fixed-point screen position and depth interpolant, in one 16 bytes.
typedef struct {
    int2 screen;
    double depth;
} Projected;

INLINE void project_vertices(__global const double *vertices,     // [n_vertices][3]
                             __global const double *cam,          // [CAMERA_STRIDE]
                             const uint n_vertices, const int width, const int height,
                             const int orthographic,
                             __global Projected *projected,       // [n_vertices]
                             __global int *status)
{
    for (uint i = 0; i < n_vertices; ++i) {
        const double px = vertices[3 * (size_t)i] - cam[0];
        const double py = vertices[3 * (size_t)i + 1] - cam[1];
        const double pz = vertices[3 * (size_t)i + 2] - cam[2];
        const double x = px * cam[3] + py * cam[4] + pz * cam[5];
        const double y = px * cam[6] + py * cam[7] + pz * cam[8];
        const double z = px * cam[9] + py * cam[10] + pz * cam[11];
        const double scale = cam[12];
        const double w = orthographic ? 1.0 : 1.0 / z;   // one division: they are slow
        const double sx = 0.5 * width + scale * (x * w);
        const double sy = 0.5 * height - scale * (y * w);
        if (!(z > 0.0 && sx < GUARD_BAND && sx > -GUARD_BAND && sy < GUARD_BAND
              && sy > -GUARD_BAND)) {
            atomic_or(status, STATUS_OUT_OF_RANGE);
            projected[i].screen = (int2)(0, 0);
            projected[i].depth = 1.0;
            continue;
        }
        projected[i].screen = (int2)(round_half_even(sx * SUBPIXEL),
                                     round_half_even(sy * SUBPIXEL));
        const double a = cam[13], b = cam[14];
        projected[i].depth = orthographic ? (z - a) * b : (a - z) * b * w;
    }
}

// First pixel index whose centre is at or right of a fixed-point coordinate, clamped at 0.
INLINE int first_pixel(const int fixed)
{
    return fixed <= HALF_PIXEL ? 0 : (fixed - HALF_PIXEL + SUBPIXEL - 1) / SUBPIXEL;
}

// Last pixel index whose centre is at or left of a fixed-point coordinate (-1 if none).
INLINE int last_pixel(const int fixed)
{
    return fixed < HALF_PIXEL ? -1 : (fixed - HALF_PIXEL) / SUBPIXEL;
}

// Once per mesh: flag the faces with zero area in space (a point, or collinear corners). They
// cover nothing, even where snapping to the pixel grid would give their projection some area.
__kernel void flag_flat_faces(__global const uint *faces,          // [n_faces][3]
                              __global const double *vertices,     // [n_vertices][3]
                              const uint n_faces,
                              __global uchar *flat)                // [n_faces]
{
    const uint o = get_global_id(0);
    if (o >= n_faces) return;
    const double3 a = vload3(faces[3 * (size_t)o], vertices);
    const double3 b = vload3(faces[3 * (size_t)o + 1], vertices);
    const double3 c = vload3(faces[3 * (size_t)o + 2], vertices);
    const double3 n = cross(b - a, c - a);
    flat[o] = n.x == 0.0 && n.y == 0.0 && n.z == 0.0;
}

// What rasterisation needs of one triangle in one view.
typedef struct {
    int2 a, b, c;                // fixed-point corners, ordered so the interior is on the left
    int x0, y0, x1, y1;          // pixel range of the centres in the box, inclusive
    long area2;                  // twice the area on the grid, in 1/65536 pixel^2, > 0
    double da, db, dc;           // depth interpolants of a, b and c
    float w_a, dw_dx, dw_dy;     // depth plane: w = (w_a + (Y - a.y) dw_dy) + (X - a.x) dw_dx
} Triangle;

// Setup of face k (in walk order) from its projected corners: false when it can cover
// nothing (zero area in space or on the grid) or, unless `subpixel`, when its box holds no
// pixel centre of the image.
INLINE bool setup_triangle(__global const uint *faces, __global const uchar *flat,
                           __global const Projected *p, const uint k, const int width,
                           const int height, const int subpixel, __private Triangle *t)
{
    const uint ia = faces[3 * (size_t)k], ib0 = faces[3 * (size_t)k + 1];
    const uint ic0 = faces[3 * (size_t)k + 2];
    const int2 a = p[ia].screen, b0 = p[ib0].screen, c0 = p[ic0].screen;
    const long signed_area2 = (long)(b0.x - a.x) * (c0.y - a.y) - (long)(b0.y - a.y) * (c0.x - a.x);
    t->x0 = first_pixel(smaller(a.x, smaller(b0.x, c0.x)));
    t->y0 = first_pixel(smaller(a.y, smaller(b0.y, c0.y)));
    t->x1 = smaller(width - 1, last_pixel(larger(a.x, larger(b0.x, c0.x))));
    t->y1 = smaller(height - 1, last_pixel(larger(a.y, larger(b0.y, c0.y))));
    const bool no_centre = t->x0 > t->x1 || t->y0 > t->y1;
    if (signed_area2 == 0 || (no_centre && !subpixel) || flat[k]) return false;
    // two-sided: reorder so the interior is on the positive side, by selects (a branch on the
    // orientation would be mispredicted half the time)
    const bool flip = signed_area2 < 0;
    const uint ib = flip ? ic0 : ib0, ic = flip ? ib0 : ic0;
    t->a = a; t->b = flip ? c0 : b0; t->c = flip ? b0 : c0;
    t->area2 = flip ? -signed_area2 : signed_area2;
    t->da = p[ia].depth; t->db = p[ib].depth; t->dc = p[ic].depth;
    return true;
}

// The depth interpolant (see project_vertices) as a plane over the screen, solved in double
// and evaluated in float.
INLINE void solve_depth_plane(__private Triangle *t)
{
    const int2 a = t->a, b = t->b, c = t->c;
    const double da = t->da, db = t->db, dc = t->dc;
    t->w_a = (float)da;
    t->dw_dx = (float)((-(double)(c.y - b.y) * da - (double)(a.y - c.y) * db
                        - (double)(b.y - a.y) * dc) / (double)t->area2);
    t->dw_dy = (float)(((double)(c.x - b.x) * da + (double)(a.x - c.x) * db
                        + (double)(b.x - a.x) * dc) / (double)t->area2);
}

// The plane's depth interpolant at fixed-point (X, Y), as fine rasterisation evaluates it.
INLINE float plane_depth(const __private Triangle *t, const int X, const int Y)
{
    return (t->w_a + (float)(Y - t->a.y) * t->dw_dy) + (float)(X - t->a.x) * t->dw_dx;
}

// A (depth, face) key: nearer keys are smaller, equal depths order by face index.
INLINE ulong depth_key(const float w, const uint o, const int orthographic)
{
    const uint nearness = orthographic ? as_uint(w) : ~as_uint(w);   // grows, or shrinks, with z
    return ((ulong)nearness << 32) | (ulong)o;
}

// Coarse rasterisation: flag every tile the triangle's pixel box touches.
INLINE void mark_tiles(const __private Triangle *t, __global uchar *marks, const int tiles_x)
{
    const int tx0 = t->x0 / TILE, ty0 = t->y0 / TILE, tx1 = t->x1 / TILE, ty1 = t->y1 / TILE;
    if (tx1 - tx0 <= 1 && ty1 - ty0 <= 1) {     // at most 2 x 2 tiles, the common case: no loop
        marks[ty0 * tiles_x + tx0] = 1;
        marks[ty0 * tiles_x + tx1] = 1;
        marks[ty1 * tiles_x + tx0] = 1;
        marks[ty1 * tiles_x + tx1] = 1;
        return;
    }
    for (int ty = ty0; ty <= ty1; ++ty)
        for (int tx = tx0; tx <= tx1; ++tx)
            marks[ty * tiles_x + tx] = 1;
}

// Top-left rule for an edge vector (dx, dy) with the interior on its positive side (y down):
// left edges run upwards, top edges run right. Exactly one of d and -d qualifies, so a pixel
// centre on a shared edge belongs to exactly one of the two faces.
INLINE long edge_bias(const int dx, const int dy)
{
    return (dy < 0 || (dy == 0 && dx > 0)) ? 0 : 1;
}

// Edge function of p -> q at fixed-point (X, Y): positive on the interior side.
INLINE long edge_value(const int2 p, const int2 q, const long X, const long Y)
{
    return (long)(q.x - p.x) * (Y - p.y) - (long)(q.y - p.y) * (X - p.x);
}

// A triangle whose box holds one pixel centre: test that sample alone and, where inside, keep
// the nearer key; the same arithmetic as fine_rasterise without the 16-lane block. Returns
// whether the centre is inside.
INLINE bool one_sample(const __private Triangle *t, const uint o, const int orthographic,
                       __global ulong *keys, const int stride, __global uchar *marks,
                       const int tiles_x)
{
    const int2 a = t->a, b = t->b, c = t->c;
    const int X = t->x0 * SUBPIXEL + HALF_PIXEL, Y = t->y0 * SUBPIXEL + HALF_PIXEL;
    const bool inside = edge_value(b, c, X, Y) >= edge_bias(c.x - b.x, c.y - b.y)
                        && edge_value(c, a, X, Y) >= edge_bias(a.x - c.x, a.y - c.y)
                        && edge_value(a, b, X, Y) >= edge_bias(b.x - a.x, b.y - a.y);
    if (!inside) return false;
    const ulong candidate = depth_key(plane_depth(t, X, Y), o, orthographic);
    __global ulong *key = keys + t->y0 * stride + t->x0;
    *key = candidate < *key ? candidate : *key;
    marks[(t->y0 / TILE) * tiles_x + t->x0 / TILE] = 1;
    return true;
}

// Fine rasterisation of face o: keep its key in every covered pixel where it is nearer, and
// say whether it covered any. keys has `stride` keys per row and BLOCK - 1 spare rows and
// columns for blocks that reach past the box.
INLINE bool fine_rasterise(const __private Triangle *t, const uint o, const int orthographic,
                           __global ulong *keys, const int stride)
{
    const int2 a = t->a, b = t->b, c = t->c;
    const long bias0 = edge_bias(c.x - b.x, c.y - b.y);
    const long bias1 = edge_bias(a.x - c.x, a.y - c.y);
    const long bias2 = edge_bias(b.x - a.x, b.y - a.y);
    // edge functions across a block (dE/dX = p.y - q.y, dE/dY = q.x - p.x per pixel)
    const longv offset0 = (BLOCK_X * (long)(b.y - c.y) + BLOCK_Y * (long)(c.x - b.x)) * SUBPIXEL;
    const longv offset1 = (BLOCK_X * (long)(c.y - a.y) + BLOCK_Y * (long)(a.x - c.x)) * SUBPIXEL;
    const longv offset2 = (BLOCK_X * (long)(a.y - b.y) + BLOCK_Y * (long)(b.x - a.x)) * SUBPIXEL;
    longv covered = 0;
    for (int by = t->y0; by <= t->y1; by += BLOCK) {
        for (int bx = t->x0; bx <= t->x1; bx += BLOCK) {
            const int X = bx * SUBPIXEL + HALF_PIXEL, Y = by * SUBPIXEL + HALF_PIXEL;
            const longv inside = (edge_value(b, c, X, Y) + offset0 >= bias0)
                                 & (edge_value(c, a, X, Y) + offset1 >= bias1)
                                 & (edge_value(a, b, X, Y) + offset2 >= bias2)
                                 & (BLOCK_X <= (long)(t->x1 - bx))
                                 & (BLOCK_Y <= (long)(t->y1 - by));
            // depth interpolant at each pixel centre: (w_a + dY dw_dy) + dX dw_dx
            const intv dX = (intv)(X - a.x) + INT_BLOCK_X * SUBPIXEL;
            const intv dY = (intv)(Y - a.y) + INT_BLOCK_Y * SUBPIXEL;
            const floatv w = (t->w_a + CONVERT(float, dY) * t->dw_dy)
                             + CONVERT(float, dX) * t->dw_dx;
            const uintv nearness = orthographic ? AS(uint, w) : ~AS(uint, w);  // as depth_key
            const ulongv candidate = (CONVERT(ulong, nearness) << 32) | (ulong)o;
            __global ulong *block = keys + by * stride + bx;
            update_block_row(block, candidate.s0123, inside.s0123);
            update_block_row(block + stride, candidate.s4567, inside.s4567);
            update_block_row(block + 2 * stride, candidate.s89ab, inside.s89ab);
            update_block_row(block + 3 * stride, candidate.scdef, inside.scdef);
            covered |= inside;
        }
    }
    const long4 any = covered.s0123 | covered.s4567 | covered.s89ab | covered.scdef;
    return (any.x | any.y | any.z | any.w) != 0;
}

// A face that covered no pixel centre, kept until the view's keys are final.
typedef struct {
    uint face;                   // mesh index
    uint pixel;                  // key index (y * stride + x) of the pixel holding its centroid
    float depth;                 // its plane's depth interpolant at that pixel's centre
    uint area2;                  // twice its area on the grid, 1/65536 pixel^2, at most AREA2_CAP
} Candidate;

// Keep face o, which covered no pixel centre, in *kept when its centroid lies on the image;
// returns how many were kept (0 or 1).
INLINE uint add_candidate(const __private Triangle *t, const uint o, const int width,
                          const int height, const int stride, __global Candidate *kept)
{
    const int2 sum = t->a + t->b + t->c;    // three times the centroid
    if (sum.x < 0 || sum.y < 0) return 0;
    const int x = sum.x / (3 * SUBPIXEL), y = sum.y / (3 * SUBPIXEL);
    if (x >= width || y >= height) return 0;
    kept->face = o;
    kept->pixel = y * stride + x;
    kept->depth = plane_depth(t, x * SUBPIXEL + HALF_PIXEL, y * SUBPIXEL + HALF_PIXEL);
    kept->area2 = (uint)(t->area2 < AREA2_CAP ? t->area2 : AREA2_CAP);
    return 1;
}

// The kept faces that are visible get their area in their count word. Visible: its pixel saw
// nothing, or the face's z there is at most one pixel's footprint behind the resolved
// surface's z_s: z <= z_s (1 + 1 / scale) in perspective (a pixel spans z / scale there), or
// z <= z_s + 1 / scale orthographic, scale in pixels per unit of x / z or of x. In the depth
// interpolants d of project_vertices (camera constant b): d_s + b <= (d + b)(1 + 1 / scale) in
// perspective, where z = a b / (d + b); d <= d_s + b / scale orthographic, where z = d / b + a.
INLINE void test_candidates(__global const Candidate *kept, const uint n,
                            __global const ulong *keys, __global const double *camera,
                            const int orthographic, __global uint *counts)
{
    const double scale = camera[12], b = camera[14];
    for (uint i = 0; i < n; ++i) {
        const ulong key = keys[kept[i].pixel];
        const uint nearness = (uint)(key >> 32);
        const double d = kept[i].depth;
        const double resolved = orthographic ? as_float(nearness) : as_float(~nearness);
        const bool visible = key == EMPTY_KEY
                             || (orthographic ? d <= resolved + b / scale
                                              : (d + b) * (1.0 + 1.0 / scale) >= resolved + b);
        if (visible) counts[kept[i].face] = SUBPIXEL_FLAG | kept[i].area2;
    }
}

// Per-face pixel counts of the marked tiles; their keys and marks are cleared. With items,
// every pixel's face (or NO_FACE) is written. A background pixel adds 0 to face 0's count
// rather than branching: the face seen changes too often for a branch to be predicted.
INLINE void resolve_tiles(__global ulong *keys, const int stride, __global uchar *marks,
                          const int width, const int height, __global uint *counts,
                          const int write_items, __global uint *items)
{
    const int tiles_x = (width + TILE - 1) / TILE, tiles_y = (height + TILE - 1) / TILE;
    for (int tile = 0; tile < tiles_x * tiles_y; ++tile) {
        const bool marked = marks[tile];
        if (!marked && !write_items) continue;
        marks[tile] = 0;
        const int x0 = (tile % tiles_x) * TILE, y0 = (tile / tiles_x) * TILE;
        const int x1 = smaller(x0 + TILE, width), y1 = smaller(y0 + TILE, height);
        for (int y = y0; y < y1; ++y)
            for (int x = x0; x < x1; ++x) {
                __global ulong *key = keys + y * stride + x;
                const uint o = marked ? (uint)*key : NO_FACE;   // an empty key reads NO_FACE
                if (write_items) items[y * width + x] = o;
                if (!marked) continue;
                *key = EMPTY_KEY;
                const bool seen = o != NO_FACE;
                counts[seen ? o : 0] += seen;
            }
    }
}

// The non-zero counts in face order as (face, count) pairs; returns how many, clears counts.
INLINE uint compact_counts(__global uint *counts, const uint n_faces,
                           __global uint *nonzero_faces, __global uint *nonzero_counts)
{
    uint n = 0;
    for (uint o = 0; o < n_faces; ++o) {
        const uint count = counts[o];
        if (count == 0) continue;
        counts[o] = 0;
        nonzero_faces[n] = o;
        nonzero_counts[n] = count;
        ++n;
    }
    return n;
}

// A few work-items (one per core) share a batch of views: each takes the next view from
// next_view until none is left, and owns one set of per-view scratch buffers: screen and depth
// per vertex, keys per pixel (all EMPTY_KEY), marks per tile and counts per face (all zero),
// which it leaves as it found them, and the kept sub-pixel faces. Outputs per view: its
// non-zero count words (nonzeros[view] of them, in face order, at [view][0..]: a pixel count,
// or SUBPIXEL_FLAG | twice the area of a visible face that covered no pixel centre) and, with
// write_items, its item buffer.
__kernel void rasterise_views(__global const double *vertices,      // [n_vertices][3]
                              __global const uint *faces,           // [n_faces][3], walk order
                              __global const uint *face_ids,        // [n_faces] mesh index of each
                              __global const uchar *flat,           // [n_faces], walk order
                              const uint n_vertices, const uint n_faces,
                              __global const double *cameras,       // [n_views][CAMERA_STRIDE]
                              const uint n_views,
                              __global uint *next_view,             // zeroed
                              const int width, const int height,
                              const int orthographic,
                              __global Projected *projected,        // [workers][n_vertices]
                              __global int *status,                 // zeroed
                              __global ulong *keys,                 // [workers][height + 3][stride]
                              const int stride,                     // >= width + 3
                              __global uchar *marks,                // [workers][tiles]
                              __global uint *counts,                // [workers][n_faces]
                              __global uint *nonzero_faces,         // [n_views][n_faces]
                              __global uint *nonzero_counts,        // [n_views][n_faces]
                              __global uint *nonzeros,              // [n_views]
                              const int write_items,
                              __global uint *items,                 // [n_views][height][width]
                              const int subpixel,
                              __global Candidate *candidates)       // [workers][n_faces]
{
    const size_t worker = get_global_id(0);
    const int tiles_x = (width + TILE - 1) / TILE, tiles_y = (height + TILE - 1) / TILE;
    __global Projected *own_projected = projected + worker * n_vertices;
    __global ulong *own_keys = keys + worker * stride * (height + BLOCK - 1);
    __global uchar *own_marks = marks + worker * tiles_x * tiles_y;
    __global uint *own_counts = counts + worker * n_faces;
    __global Candidate *own_candidates = candidates + (subpixel ? worker * n_faces : 0);
    for (size_t view; (view = atomic_inc(next_view)) < n_views;) {
        __global const double *camera = cameras + view * CAMERA_STRIDE;
        project_vertices(vertices, camera, n_vertices, width, height, orthographic,
                         own_projected, status);
        uint n_candidates = 0;
        for (uint k = 0; k < n_faces; ++k) {
            Triangle t;
            if (!setup_triangle(faces, flat, own_projected, k, width, height, subpixel, &t))
                continue;
            solve_depth_plane(&t);
            const uint o = face_ids[k];
            bool covered = false;
            if (t.x0 == t.x1 && t.y0 == t.y1) {
                covered = one_sample(&t, o, orthographic, own_keys, stride, own_marks, tiles_x);
            } else if (t.x0 <= t.x1 && t.y0 <= t.y1) {
                mark_tiles(&t, own_marks, tiles_x);
                covered = fine_rasterise(&t, o, orthographic, own_keys, stride);
            }
            if (subpixel && !covered)
                n_candidates += add_candidate(&t, o, width, height, stride,
                                              own_candidates + n_candidates);
        }
        test_candidates(own_candidates, n_candidates, own_keys, camera, orthographic, own_counts);
        resolve_tiles(own_keys, stride, own_marks, width, height, own_counts, write_items,
                      items + view * width * height);
        nonzeros[view] = compact_counts(own_counts, n_faces, nonzero_faces + view * n_faces,
                                        nonzero_counts + view * n_faces);
    }
}
