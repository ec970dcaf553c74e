// Item-buffer rasteriser for vbao-mesh (SPEC section 3), in the stages of cudaraster:
//   flag_flat_faces    -> once per mesh: faces of zero area in space cover nothing
//   rasterise_views    -> one work-item per core takes views one by one; for each view
//     project_vertices -> vertex transform and snapping to the 1/256-pixel fixed-point grid,
//                         LANES vertices at a time in vector lanes,
//   then it walks the view's faces in order, LANES at a time, one per vector lane:
//     setup_faces      -> oriented corners, pixel bounding boxes and depth planes, and which
//                         faces can cover nothing (degenerate faces; off-screen ones too
//                         unless sub-pixel faces are asked for and they are under 4 pixels): a
//                         patch of such faces ends here; the samples of small faces (at most
//                         2 x 2 pixel centres, most faces of big meshes) are tested here too,
//                         with 32-bit edge functions
//     rasterise_lanes  -> lane by lane: small faces keep their samples' keys, larger ones go
//                         through coarse and fine rasterisation, and with sub-pixel faces a face
//                         under 4 pixels is kept with its projected area and the pixel centres
//                         it holds or, holding none, its centroid's pixel and its depth there
//     mark_tiles       -> coarse rasterisation: the TILE x TILE screen tiles the box touches
//     fine_rasterise   -> 4 x 4 pixel blocks in vector lanes, fixed-point edge functions with a
//                         top-left rule, a depth test on (depth, face) keys in the view's buffer
//   then, per view,
//     test_candidates  -> a kept face that holds no centre and whose depth at its centroid's
//                         pixel centre is not behind the depth that pixel resolved (by more than
//                         a pixel's footprint), nor behind the plane of a face seen at one of the
//                         four centres around its centroid whose depth runs against its own,
//                         is visible: its count word holds its projected area (SUBPIXEL_FLAG set);
//                         the four centres' faces are tested together in vector lanes
//                         (hidden_by_cell), each face's corners one gather from its mesh index
//     resolve_tiles    -> the marked tiles' keys become per-face pixel counts (and, when asked,
//                         the item buffer); keys and marks are left cleared for the next view
//     share_areas      -> a kept face that holds centres counts its area x the share it won
//     compact_counts   -> the view's non-zero counts in face order, counts left cleared
//                         (or weighted_sums -> the channel's sums of them, for a second pass).
// There is no binning pass: on a CPU a view's key buffer stays in cache while its faces stream
// by in walk order, and copying every triangle into per-tile lists cost more than it saved.
// Coverage is exact integer arithmetic; depth is a plane solved in double and evaluated in float
// at pixel centres, and equal depths go to the lower face index, bit for bit on every run.

#pragma OPENCL EXTENSION cl_khr_fp64 : enable
#pragma OPENCL FP_CONTRACT OFF

#define SUBPIXEL_BITS 8
#define SUBPIXEL 256            // 1 << SUBPIXEL_BITS
#define HALF_PIXEL 128          // pixel centres sit at (i + 0.5) pixels
#define GUARD_BAND 524288.0     // |screen coordinate| limit in pixels: edge products fit 64 bits
#define CAMERA_STRIDE 16        // doubles per camera: eye, right, up, forward (xyz), scale, a, b
#define NO_FACE 0xFFFFFFFFu
#define SUBPIXEL_FLAG 0x80000000u  // a count word that holds twice a small face's visible area
#define SMALL_AREA2 (4 << 17)      // twice 4 pixels of area, in 1/65536 pixel^2: faces under it
                                   // count their visible area with sub-pixel faces
#define AREA_SCALE 0x1p-17         // 2^-AREA2_BITS: pixels of area per unit of a flagged word
#define EMPTY_KEY 0xFFFFFFFFFFFFFFFFul

// PoCL leaves plain inline functions out of line, and a call per face or pixel costs dearly.
#define INLINE static inline __attribute__((always_inline))

// Fetch the cache line of a key ahead of a write to it: Clang's builtin (a CPU's prefetch
// instruction) where the compiler is Clang, as PoCL's is; elsewhere OpenCL C's prefetch(), a
// hint a compiler may ignore, so that every OpenCL compiler builds the kernel.
#ifdef __clang__
#define PREFETCH_KEY_FOR_WRITE(key) __builtin_prefetch((key), 1, 3)
#else
#define PREFETCH_KEY_FOR_WRITE(key) prefetch((key), 1)
#endif

#ifndef TILE
#define TILE 8                  // edge of the tiles that resolve_tiles walks, in pixels
#endif

// Fine rasterisation covers a triangle's pixels in BLOCK x BLOCK blocks, a row of the block at
// a time in OpenCL vector types: lane i is pixel i of the row.
#define BLOCK 4
#define ROW_X ((long4)(0, 1, 2, 3))
#define INT_ROW_X ((int4)(0, 1, 2, 3))

// Vertices are projected and faces set up LANES at a time, one per vector lane: at a million
// faces and more most faces hold at most one pixel centre, and their setup, not their pixels,
// is the work.
// No vector is wider than 256 bits: PoCL 3.0 (LLVM 14) compiles for a CPU it does not know,
// such as AMD Zen 4, without AVX-512 but links a kernel library built with it, and a 512-bit
// vector passed to or from that library changes its calling convention (wrong values, crashes).
#define LANES 4
#define LANE_VECTOR(type) type##4
#define CONVERT_LANES(type, x) convert_##type##4(x)
#define AS_LANES(type, x) as_##type##4(x)
#define LANE_BIT_VALUES ((intf)(1, 2, 4, 8))
#define LANE_INDICES ((intf)(0, 1, 2, 3))
typedef LANE_VECTOR(int) intf;
typedef LANE_VECTOR(uint) uintf;
typedef LANE_VECTOR(long) longf;
typedef LANE_VECTOR(ulong) ulongf;
typedef LANE_VECTOR(double) doublef;
typedef LANE_VECTOR(float) floatf;
typedef LANE_VECTOR(uint) __attribute__((aligned(4))) unaligned_uintf;
typedef LANE_VECTOR(double) __attribute__((aligned(8))) unaligned_doublef;

// The lanes where a mask is set, as the bits of a uint.
INLINE uint lane_bits(const intf mask)
{
    const intf bits = mask & LANE_BIT_VALUES;
    const int2 halves = bits.lo | bits.hi;
    return (uint)(halves.x | halves.y);
}

// Where pixel (x, y)'s key lies in a view's key buffer, per lane: every stage that reads or
// writes a key goes through here. Rows of `stride` keys; a BLOCK-wide block row at x is the
// keys at key_indices(x, y) + 0 .. BLOCK - 1.
INLINE intf key_indices(const intf x, const intf y, const int stride)
{
    return y * stride + x;
}

INLINE int key_index(const int x, const int y, const int stride)
{
    return key_indices((intf)x, (intf)y, stride).s0;
}

// Keys in one worker's buffer for an image `height` rows high, with BLOCK - 1 spare rows (and
// the spare columns in `stride`) for blocks that reach past the image.
INLINE size_t key_buffer_keys(const int stride, const int height)
{
    return (size_t)stride * (height + BLOCK - 1);
}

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

// rasterise_views' visibility modes
#define RECORD_VISIBLE 1
#define ONLY_VISIBLE 2

// status bit set when a vertex lies behind a camera or outside the guard band
#define STATUS_OUT_OF_RANGE 1

// rint() per lane for |x| < 2^51 without PoCL's out-of-line call: adding and removing
// 1.5 * 2^52 leaves the nearest integer, ties to even, in round-to-nearest arithmetic.
INLINE intf round_half_even(const doublef x)
{
    const double shift = 6755399441055744.0;
    return CONVERT_LANES(int, (x + shift) - shift);
}

// min and max of scalars or vectors, inline (PoCL calls its min and max builtins out of line)
#define SMALLER(a, b) ((a) < (b) ? (a) : (b))
#define LARGER(a, b) ((a) > (b) ? (a) : (b))

// A projected vertex: fixed-point screen position and depth interpolant, in one 16 bytes.
typedef struct {
    int2 screen;
    double depth;
} Projected;

// Project one view's vertices, LANES at a time: fixed-point screen positions and depth
// interpolants, affine on screen and of order 1 at any camera distance: (z - a) b orthographic,
// (a - z) b / z perspective, for the camera's constants a, b. A vertex behind the camera or
// outside the guard band sets the status bit.
INLINE void project_vertices(__global const double *vertices,     // [3][n_vertices]
                             __global const double *cam,          // [CAMERA_STRIDE]
                             const uint n_vertices,               // a multiple of LANES
                             const int width, const int height, const int orthographic,
                             __global Projected *projected,       // [n_vertices]
                             __global int *status)
{
    const double scale = cam[12], a = cam[13], b = cam[14];
    __global const unaligned_doublef *rows = (__global const unaligned_doublef *)vertices;
    for (uint first = 0; first < n_vertices; first += LANES) {
        const doublef px = rows[first / LANES] - cam[0];
        const doublef py = rows[(n_vertices + first) / LANES] - cam[1];
        const doublef pz = rows[(2 * (size_t)n_vertices + first) / LANES] - cam[2];
        const doublef x = px * cam[3] + py * cam[4] + pz * cam[5];
        const doublef y = px * cam[6] + py * cam[7] + pz * cam[8];
        const doublef z = px * cam[9] + py * cam[10] + pz * cam[11];
        const doublef w = orthographic ? (doublef)1.0 : 1.0 / z;
        const doublef sx = 0.5 * width + scale * (x * w);
        const doublef sy = 0.5 * height - scale * (y * w);
        const longf in_range = (z > 0.0) & (sx < GUARD_BAND) & (sx > -GUARD_BAND)
                               & (sy < GUARD_BAND) & (sy > -GUARD_BAND);
        const intf in_range32 = CONVERT_LANES(int, in_range);
        if (lane_bits(in_range32) != (1u << LANES) - 1)
            atomic_or(status, STATUS_OUT_OF_RANGE);
        const intf X = in_range32 ? round_half_even(sx * SUBPIXEL) : (intf)0;
        const intf Y = in_range32 ? round_half_even(sy * SUBPIXEL) : (intf)0;
        const doublef depth = in_range ? (orthographic ? (z - a) * b : (a - z) * b * w)
                                       : (doublef)1.0;
#pragma unroll
        for (int i = 0; i < LANES; ++i) {
            projected[first + i].screen = (int2)(X[i], Y[i]);
            projected[first + i].depth = depth[i];
        }
    }
}

// Vertex i of the vertices' x, y and z rows.
INLINE double3 vertex(__global const double *vertices, const uint n_vertices, const uint i)
{
    return (double3)(vertices[i], vertices[n_vertices + i], vertices[2 * (size_t)n_vertices + i]);
}

// Once per mesh: flag the faces with zero area in space (a point, or collinear corners). They
// cover nothing, even where snapping to the pixel grid would give their projection some area.
__kernel void flag_flat_faces(__global const uint *faces,          // [n_faces][3]
                              __global const double *vertices,     // [3][n_vertices]
                              const uint n_vertices, const uint n_faces,
                              __global uchar *flat)                // [n_faces]
{
    const uint o = get_global_id(0);
    if (o >= n_faces) return;
    const double3 a = vertex(vertices, n_vertices, faces[3 * (size_t)o]);
    const double3 b = vertex(vertices, n_vertices, faces[3 * (size_t)o + 1]);
    const double3 c = vertex(vertices, n_vertices, faces[3 * (size_t)o + 2]);
    const double3 n = cross(b - a, c - a);
    flat[o] = n.x == 0.0 && n.y == 0.0 && n.z == 0.0;
}

// First pixel index whose centre is at or right of a fixed-point coordinate, clamped at 0.
INLINE intf first_pixels(const intf fixed)
{
    return fixed <= HALF_PIXEL ? (intf)0 : (fixed - HALF_PIXEL + SUBPIXEL - 1) >> SUBPIXEL_BITS;
}

// Last pixel index whose centre is at or left of a fixed-point coordinate (-1 if none).
INLINE intf last_pixels(const intf fixed)
{
    return fixed < HALF_PIXEL ? (intf)-1 : (fixed - HALF_PIXEL) >> SUBPIXEL_BITS;
}

// Edge functions of p -> q at fixed-point (X, Y), per lane: positive on the interior side.
// Exact in 32 bits for a triangle of extent below SMALL_EXTENT and a sample in its box; in
// other lanes the products wrap (unsigned, so defined) and the caller ignores them.
INLINE intf edge_values(const intf px, const intf py, const intf qx, const intf qy,
                        const intf X, const intf Y)
{
    return AS_LANES(int, AS_LANES(uint, qx - px) * AS_LANES(uint, Y - py) - AS_LANES(uint, qy - py) * AS_LANES(uint, X - px));
}

// The top-left rule of edge_bias, per lane.
INLINE intf edge_biases(const intf dx, const intf dy)
{
    return ((dy < 0) | ((dy == 0) & (dx > 0))) + 1;   // a set mask is -1
}

// A small face: its box holds at most SMALL_BOX x SMALL_BOX pixel centres and it spans less
// than SMALL_EXTENT in x and y on the fixed-point grid (edge products then fit 32 bits).
// Most faces of big meshes are small: their samples are tested in setup, lane by lane.
#define SMALL_BOX 2
#define SAMPLES (SMALL_BOX * SMALL_BOX)
#define SMALL_EXTENT (1 << 14)

// LANES faces of one view, set up together.
typedef struct {
    intf ax, ay, bx, by, cx, cy;   // fixed-point corners, ordered so the interior is on the left
    intf x0, y0, x1, y1;           // pixel range of the centres in the box, inclusive
    floatf w_a, dw_dx, dw_dy;      // depth plane: w = (w_a + (Y - a.y) dw_dy) + (X - a.x) dw_dx
    uintf face;                    // mesh index
    ulongf sample_key[SAMPLES];    // small faces: (depth, face) key at sample s of the box,
    uintf sample_pixel[SAMPLES];   // its key index (key_indices), pixel (x0, y0) + (s % 2,
    uintf sample_tile[SAMPLES];    // s / 2), and its tile
    uintf centroid_pixel;          // key index (key_indices) of the pixel holding the centroid
    floatf centroid_depth;         // the plane's depth interpolant at that pixel's centre
    uintf area2;                   // twice the area on the grid, 1/65536 pixel^2 (of by_area lanes)
    uintf held;                    // pixel centres of the image the triangle holds (small faces;
                                   // for large ones fine rasterisation counts them)
    uint covers_sample[SAMPLES];   // lanes of small faces that cover sample s
    uint large;                    // lanes of faces that are not small but hold a pixel centre
    uint by_area;                  // with sub-pixel faces: lanes under 4 pixels (SMALL_AREA2)
    uint centroid_on_image;        // lanes whose centroid lies on the image
} FaceLanes;

// The plane's depth interpolant at fixed-point (X, Y), per lane, as fine rasterisation
// evaluates it.
INLINE floatf plane_depths(const __private FaceLanes *f, const intf X, const intf Y)
{
    return (f->w_a + CONVERT_LANES(float, Y - f->ay) * f->dw_dy) + CONVERT_LANES(float, X - f->ax) * f->dw_dx;
}

// (depth, face) keys per lane: nearer keys are smaller, equal depths order by face index.
INLINE ulongf depth_keys(const floatf w, const uintf o, const int orthographic)
{
    const uintf nearness = orthographic ? AS_LANES(uint, w) : ~AS_LANES(uint, w);  // grows, or shrinks, with z
    return (CONVERT_LANES(ulong, nearness) << 32) | CONVERT_LANES(ulong, o);
}

// Triangle setup of faces k .. k + LANES - 1 (in walk order) from their projected corners:
// which lanes can cover something, their oriented corners, pixel boxes and depth planes, and
// the samples of small faces.
// A face covers nothing when it has zero area in space or on the grid or, unless `subpixel`
// and it is under 4 pixels, when its box holds no pixel centre of the image; only the lanes
// set in `wanted` are set up.
// False when no lane can cover anything.
INLINE bool setup_faces(__global const uint *faces, __global const uint *face_ids,
                        __global const uchar *flat, __global const Projected *p, const uint k,
                        const uint wanted, const int width, const int height, const int stride,
                        const int tiles_x, const int orthographic, const int subpixel,
                        __private FaceLanes *f)
{
    intf ax, ay, bx0, by0, cx0, cy0, flats;
    doublef da, db0, dc0;
#pragma unroll
    for (int i = 0; i < LANES; ++i) {
        __global const uint *corners = faces + 3 * ((size_t)k + i);
        const Projected a = p[corners[0]], b = p[corners[1]], c = p[corners[2]];
        ax[i] = a.screen.x; ay[i] = a.screen.y; da[i] = a.depth;
        bx0[i] = b.screen.x; by0[i] = b.screen.y; db0[i] = b.depth;
        cx0[i] = c.screen.x; cy0[i] = c.screen.y; dc0[i] = c.depth;
        flats[i] = flat[k + i];
    }
    f->face = *(__global const unaligned_uintf *)(face_ids + k);
    const longf signed_area2 = CONVERT_LANES(long, bx0 - ax) * CONVERT_LANES(long, cy0 - ay)
                               - CONVERT_LANES(long, by0 - ay) * CONVERT_LANES(long, cx0 - ax);
    const intf left = SMALLER(ax, SMALLER(bx0, cx0)), right = LARGER(ax, LARGER(bx0, cx0));
    const intf top = SMALLER(ay, SMALLER(by0, cy0)), bottom = LARGER(ay, LARGER(by0, cy0));
    f->x0 = first_pixels(left);
    f->y0 = first_pixels(top);
    f->x1 = SMALLER((intf)(width - 1), last_pixels(right));
    f->y1 = SMALLER((intf)(height - 1), last_pixels(bottom));
    const intf has_centre = (f->x0 <= f->x1) & (f->y0 <= f->y1);
    const longf flip = signed_area2 < 0;
    const longf area2 = flip ? -signed_area2 : signed_area2;
    const intf by_area = CONVERT_LANES(int, area2 < SMALL_AREA2) & (intf)-(subpixel != 0);
    const intf alive = CONVERT_LANES(int, signed_area2 != 0) & (flats == 0)
                       & (has_centre | by_area) & -(((intf)wanted >> LANE_INDICES) & 1);
    if (lane_bits(alive) == 0) return false;    // common: faces come in patches
    // two-sided: reorder so the interior is on the positive side
    const intf flip32 = CONVERT_LANES(int, flip);
    f->ax = ax; f->ay = ay;
    f->bx = flip32 ? cx0 : bx0; f->by = flip32 ? cy0 : by0;
    f->cx = flip32 ? bx0 : cx0; f->cy = flip32 ? by0 : cy0;
    const doublef db = flip ? dc0 : db0, dc = flip ? db0 : dc0;
    // the depth interpolant as a plane over the screen, solved in double, evaluated in float
    const doublef area = CONVERT_LANES(double, area2 == 0 ? (longf)1 : area2);
    f->w_a = CONVERT_LANES(float, da);
    f->dw_dx = CONVERT_LANES(float, (-CONVERT_LANES(double, f->cy - f->by) * da
                               - CONVERT_LANES(double, ay - f->cy) * db
                               - CONVERT_LANES(double, f->by - ay) * dc) / area);
    f->dw_dy = CONVERT_LANES(float, (CONVERT_LANES(double, f->cx - f->bx) * da
                               + CONVERT_LANES(double, ax - f->cx) * db
                               + CONVERT_LANES(double, f->bx - ax) * dc) / area);
    // the samples of small faces
    const intf small = alive & has_centre & (f->x1 - f->x0 < SMALL_BOX)
                       & (f->y1 - f->y0 < SMALL_BOX)
                       & (right - left < SMALL_EXTENT) & (bottom - top < SMALL_EXTENT);
    // no sample where no lane is small, one where every small box holds one pixel centre
    const int samples = lane_bits(small) == 0 ? 0
                        : lane_bits(small & ((f->x1 > f->x0) | (f->y1 > f->y0))) == 0 ? 1
                        : SAMPLES;
    const intf bias_bc = edge_biases(f->cx - f->bx, f->cy - f->by);
    const intf bias_ca = edge_biases(ax - f->cx, ay - f->cy);
    const intf bias_ab = edge_biases(f->bx - ax, f->by - ay);
    intf held = 0;
#pragma unroll
    for (int s = 0; s < SAMPLES; ++s) {
        f->covers_sample[s] = 0;
        if (s >= samples) continue;
        const intf x = f->x0 + s % SMALL_BOX, y = f->y0 + s / SMALL_BOX;
        const intf X = x * SUBPIXEL + HALF_PIXEL, Y = y * SUBPIXEL + HALF_PIXEL;
        const intf inside = small & (x <= f->x1) & (y <= f->y1)
                            & (edge_values(f->bx, f->by, f->cx, f->cy, X, Y) >= bias_bc)
                            & (edge_values(f->cx, f->cy, ax, ay, X, Y) >= bias_ca)
                            & (edge_values(ax, ay, f->bx, f->by, X, Y) >= bias_ab);
        f->sample_key[s] = depth_keys(plane_depths(f, X, Y), f->face, orthographic);
        f->sample_pixel[s] = AS_LANES(uint, key_indices(x, y, stride));
        f->sample_tile[s] = AS_LANES(uint, (y / TILE) * tiles_x + x / TILE);
        f->covers_sample[s] = lane_bits(inside);
        held -= inside;
    }
    f->held = AS_LANES(uint, held);
    f->large = lane_bits(alive & has_centre & ~small);
    // with sub-pixel faces, one under 4 pixels is kept with its area, and its centroid's pixel
    const intf sum_x = ax + f->bx + f->cx, sum_y = ay + f->by + f->cy;  // 3 x the centroid
    const intf x = sum_x / (3 * SUBPIXEL), y = sum_y / (3 * SUBPIXEL);
    const intf on_image = (sum_x >= 0) & (sum_y >= 0) & (x < width) & (y < height);
    f->centroid_pixel = AS_LANES(uint, key_indices(x, y, stride));   // wraps off the image: unused
    f->centroid_depth = plane_depths(f, x * SUBPIXEL + HALF_PIXEL, y * SUBPIXEL + HALF_PIXEL);
    f->area2 = CONVERT_LANES(uint, area2);   // wraps for large faces: unused
    f->by_area = lane_bits(alive & by_area);
    f->centroid_on_image = lane_bits(on_image);
    return true;
}

// Fine rasterisation needs of one triangle: lane i of a FaceLanes.
typedef struct {
    int2 a, b, c;                // fixed-point corners, ordered so the interior is on the left
    int x0, y0, x1, y1;          // pixel range of the centres in the box, inclusive
    float w_a, dw_dx, dw_dy;     // depth plane: w = (w_a + (Y - a.y) dw_dy) + (X - a.x) dw_dx
} Triangle;

INLINE Triangle lane_triangle(const __private FaceLanes *f, const int i)
{
    Triangle t;
    t.a = (int2)(f->ax[i], f->ay[i]); t.b = (int2)(f->bx[i], f->by[i]);
    t.c = (int2)(f->cx[i], f->cy[i]);
    t.x0 = f->x0[i]; t.y0 = f->y0[i]; t.x1 = f->x1[i]; t.y1 = f->y1[i];
    t.w_a = f->w_a[i]; t.dw_dx = f->dw_dx[i]; t.dw_dy = f->dw_dy[i];
    return t;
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

// Fine rasterisation of face o: keep its key in every covered pixel where it is nearer, and
// return how many pixel centres it covers. keys has BLOCK - 1 spare rows and columns for
// blocks that reach past the box (key_buffer_keys).
INLINE uint fine_rasterise(const __private Triangle *t, const uint o, const int orthographic,
                           __global ulong *keys, const int stride)
{
    const int2 a = t->a, b = t->b, c = t->c;
    const long bias0 = edge_bias(c.x - b.x, c.y - b.y);
    const long bias1 = edge_bias(a.x - c.x, a.y - c.y);
    const long bias2 = edge_bias(b.x - a.x, b.y - a.y);
    // edge functions along a row of a block (dE/dX = p.y - q.y per pixel), stepped from block
    // to block (BLOCK pixels right) and row to row (dE/dY = q.x - p.x per pixel down): exact
    // 64-bit integers, equal to edge_value at every pixel centre
    const long4 along0 = ROW_X * ((long)(b.y - c.y) * SUBPIXEL);
    const long4 along1 = ROW_X * ((long)(c.y - a.y) * SUBPIXEL);
    const long4 along2 = ROW_X * ((long)(a.y - b.y) * SUBPIXEL);
    const long right0 = (long)(b.y - c.y) * (BLOCK * SUBPIXEL);
    const long right1 = (long)(c.y - a.y) * (BLOCK * SUBPIXEL);
    const long right2 = (long)(a.y - b.y) * (BLOCK * SUBPIXEL);
    const long down0 = (long)(c.x - b.x) * SUBPIXEL;
    const long down1 = (long)(a.x - c.x) * SUBPIXEL;
    const long down2 = (long)(b.x - a.x) * SUBPIXEL;
    const int X0 = t->x0 * SUBPIXEL + HALF_PIXEL;
    long4 held = 0;
    for (int by = t->y0; by <= t->y1; by += BLOCK) {
        const int Y0 = by * SUBPIXEL + HALF_PIXEL;
        long4 block0 = edge_value(b, c, X0, Y0) + along0;
        long4 block1 = edge_value(c, a, X0, Y0) + along1;
        long4 block2 = edge_value(a, b, X0, Y0) + along2;
        for (int bx = t->x0; bx <= t->x1; bx += BLOCK) {
            const int X = bx * SUBPIXEL + HALF_PIXEL;
            const long4 in_box_x = ROW_X <= (long)(t->x1 - bx);
            // depth interpolant at each pixel centre: (w_a + dY dw_dy) + dX dw_dx
            const float4 dX = convert_float4((int4)(X - a.x) + INT_ROW_X * SUBPIXEL);
            long4 e0 = block0, e1 = block1, e2 = block2;
#pragma unroll
            for (int row = 0; row < BLOCK; ++row) {
                const int Y = (by + row) * SUBPIXEL + HALF_PIXEL;
                const long4 inside = (e0 >= bias0) & (e1 >= bias1) & (e2 >= bias2)
                                     & in_box_x & (long4)-(long)(by + row <= t->y1);
                const float4 w = (t->w_a + (float)(Y - a.y) * t->dw_dy) + dX * t->dw_dx;
                const uint4 nearness = orthographic ? as_uint4(w) : ~as_uint4(w);  // as depth_keys
                const ulong4 candidate = (convert_ulong4(nearness) << 32) | (ulong)o;
                update_block_row(keys + key_index(bx, by + row, stride), candidate, inside);
                held -= inside;
                e0 += down0; e1 += down1; e2 += down2;
            }
            block0 += right0; block1 += right1; block2 += right2;
        }
    }
    return (uint)(held.x + held.y + held.z + held.w);
}

// A face under 4 pixels, kept until the view's keys are final.
typedef struct {
    uint face;                   // mesh index
    uint area2;                  // twice its area on the grid, 1/65536 pixel^2, below SMALL_AREA2
    uint pixel_or_held;          // holding no pixel centre: the key index (key_indices) of the
                                 // pixel holding its centroid; else how many centres it holds
    float depth;                 // holding none: its plane's depth interpolant at that pixel's
                                 // centre
} Candidate;

// Where a view's kept faces go: those that hold no pixel centre from the start of `kept` up,
// those that hold centres from slot `capacity` (the walked faces) down.
typedef struct {
    __global Candidate *kept;
    uint capacity;
    uint tested;                 // faces holding none, at kept[0 .. tested)
    uint shared;                 // faces holding centres, at kept[capacity - shared .. capacity)
} KeptFaces;

// The lanes' keys: small faces keep theirs where nearer, large ones are rasterised, and with
// sub-pixel faces those under 4 pixels that hold a pixel centre, or whose centroid lies on the
// image, are appended to their list of *kept, in lane order.
INLINE void rasterise_lanes(const __private FaceLanes *f, const int orthographic,
                            __global ulong *keys, const int stride, __global uchar *marks,
                            const int tiles_x, __private KeptFaces *kept)
{
    // the large lanes' key rows, fetched ahead of their fine rasterisation (which waits on its
    // key loads): the first and last key of each block row a face's blocks reach
    for (uint lanes = f->large; lanes != 0; lanes &= lanes - 1) {
        const int i = __builtin_ctz(lanes);
        const int x0 = f->x0[i], x1 = x0 + (f->x1[i] - x0) / BLOCK * BLOCK + BLOCK - 1;
        const int y1 = f->y0[i] + (f->y1[i] - f->y0[i]) / BLOCK * BLOCK + BLOCK - 1;
        for (int y = f->y0[i]; y <= y1; ++y) {
            PREFETCH_KEY_FOR_WRITE(keys + key_index(x0, y, stride));
            PREFETCH_KEY_FOR_WRITE(keys + key_index(x1, y, stride));
        }
    }
    for (int s = 0; s < SAMPLES; ++s)
        for (uint lanes = f->covers_sample[s]; lanes != 0; lanes &= lanes - 1) {
            const int i = __builtin_ctz(lanes);
            __global ulong *key = keys + f->sample_pixel[s][i];
            *key = f->sample_key[s][i] < *key ? f->sample_key[s][i] : *key;
            marks[f->sample_tile[s][i]] = 1;
        }
    uintf held = f->held;
    for (uint lanes = f->large; lanes != 0; lanes &= lanes - 1) {
        const int i = __builtin_ctz(lanes);
        const Triangle t = lane_triangle(f, i);
        mark_tiles(&t, marks, tiles_x);
        held[i] = fine_rasterise(&t, f->face[i], orthographic, keys, stride);
    }
    if (f->by_area == 0) return;                 // always so without sub-pixel faces
    const intf holds = held != 0;
    const uint shared_lanes = f->by_area & lane_bits(holds);
    const uint tested_lanes = f->by_area & ~lane_bits(holds) & f->centroid_on_image;
    const uintf pixel_or_held = holds ? held : f->centroid_pixel;
    // every lane's candidate is written, in order, over the free slot of its list: unrolled,
    // each lane's fields are read from registers, and no branch is mispredicted. The lists
    // never meet: before face k, at most k faces are kept.
    __global Candidate *const top = kept->kept + kept->capacity - 1;
    uint tested = kept->tested, shared = kept->shared;
#pragma unroll
    for (int i = 0; i < LANES; ++i) {
        __global Candidate *slot = holds[i] ? top - shared : kept->kept + tested;
        *(__global uint4 *)slot = (uint4)(f->face[i], f->area2[i], pixel_or_held[i],
                                          as_uint(f->centroid_depth[i]));
        tested += (tested_lanes >> i) & 1;
        shared += (shared_lanes >> i) & 1;
    }
    kept->tested = tested;
    kept->shared = shared;
}

// How far a depth interpolant d lies behind a surface's d_s beyond one pixel's footprint
// (positive: further), as test_candidates compares them: z <= z_s (1 + 1 / scale) in
// perspective (a pixel spans z / scale there), or z <= z_s + 1 / scale orthographic, scale in
// pixels per unit of x / z or of x. In the depth interpolants d of project_vertices (camera
// constant b): d_s + b <= (d + b)(1 + 1 / scale) in perspective, where z = a b / (d + b);
// d <= d_s + b / scale orthographic, where z = d / b + a.
INLINE double behind(const double d, const double d_s, const double scale, const double b,
                     const int orthographic)
{
    return orthographic ? d - (d_s + b / scale) : (d_s + b) - (d + b) * (1.0 + 1.0 / scale);
}

// The depth gradients (gx, gy) of planes through fixed-point corners a, b, c with depth
// interpolants da, db, dc, per grid unit, in double, four planes at a time (each lane as scalar
// code would give it).
INLINE void plane_gradients(const long4 ax, const long4 ay, const long4 bx, const long4 by,
                            const long4 cx, const long4 cy, const double4 da, const double4 db,
                            const double4 dc, __private double4 *gx, __private double4 *gy)
{
    const double4 area2 = convert_double4((bx - ax) * (cy - ay) - (by - ay) * (cx - ax));
    *gx = ((convert_double4(by - cy) * da + convert_double4(cy - ay) * db)
           + convert_double4(ay - by) * dc) / area2;
    *gy = ((convert_double4(cx - bx) * da + convert_double4(ax - cx) * db)
           + convert_double4(bx - ax) * dc) / area2;
}

// Whether a face whose own depth at the point C = (X3, Y3) / 3 on the fixed-point grid is `own`
// and whose gradient is `slope` lies `behind` the plane of any face seen at the four pixel
// centres `at` (key indices) around C while its depth runs against that face's: test_candidates'
// part (2). Four lanes, one per centre; a lane is left out where `inside` is clear, where the
// centre saw nothing, or where its face was seen at an earlier lane (its answer is that lane's).
// Each face's plane at C comes from its barycentric weights there (integer edge functions at
// 3x scale: exact in 64 bits inside the guard band), in double, as scalar code would give it:
// the lanes only let the gathers of the four faces' corners overlap. `corners` holds each mesh
// face's corners (indices into the view's projected vertices) by mesh index, so that a face
// seen in a key is one gather from its corners.
INLINE bool hidden_by_cell(__global const ulong *keys, const int4 at, const int4 inside,
                           __global const uint *corners, __global const Projected *p,
                           const long X3, const long Y3, const double own, const double2 slope,
                           const double scale, const double b, const int orthographic)
{
    uint4 seen;
#pragma unroll
    for (int lane = 0; lane < 4; ++lane) {
        const ulong key = keys[at[lane]];
        seen[lane] = inside[lane] && key != EMPTY_KEY ? (uint)key : NO_FACE;
    }
    const int4 used = (seen != NO_FACE) & ((seen != seen.s0000) | (int4)(-1, 0, 0, 0))
                      & ((seen != seen.s1111) | (int4)(-1, -1, 0, 0))
                      & ((seen != seen.s2222) | (int4)(-1, -1, -1, 0));
    long4 ax, ay, bx, by, cx, cy;
    double4 da, db, dc;
#pragma unroll
    for (int lane = 0; lane < 4; ++lane) {
        __global const uint *of = corners + 3 * (size_t)(used[lane] ? seen[lane] : 0);
        const Projected a = p[of[0]], b = p[of[1]], c = p[of[2]];
        ax[lane] = a.screen.x; ay[lane] = a.screen.y; da[lane] = a.depth;
        bx[lane] = b.screen.x; by[lane] = b.screen.y; db[lane] = b.depth;
        cx[lane] = c.screen.x; cy[lane] = c.screen.y; dc[lane] = c.depth;
    }
    const long4 area2 = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax);
    const long4 wa = (3 * cx - 3 * bx) * (Y3 - 3 * by) - (3 * cy - 3 * by) * (X3 - 3 * bx);
    const long4 wb = (3 * ax - 3 * cx) * (Y3 - 3 * cy) - (3 * ay - 3 * cy) * (X3 - 3 * cx);
    const long4 wc = (3 * bx - 3 * ax) * (Y3 - 3 * ay) - (3 * by - 3 * ay) * (X3 - 3 * ax);
    const double4 at_c = ((convert_double4(wa) * da + convert_double4(wb) * db)
                          + convert_double4(wc) * dc) / convert_double4(9 * area2);
    double4 gx, gy;
    plane_gradients(ax, ay, bx, by, cx, cy, da, db, dc, &gx, &gy);
    double4 further;
#pragma unroll
    for (int lane = 0; lane < 4; ++lane)
        further[lane] = behind(own, at_c[lane], scale, b, orthographic);
    const long4 hides = convert_long4(used) & (further > 0.0)
                        & (slope.x * gx + slope.y * gy < 0.0);
    const long2 halves = hides.lo | hides.hi;
    return (halves.x | halves.y) != 0;
}

// The kept faces that hold no pixel centre and are visible get their area in their count word
// (the others 0, as it was). Visible: (1) its centroid's pixel saw nothing, or the face's
// plane there is not `behind` the resolved surface's depth; and (2) at none of the four pixel
// centres around its centroid C (the cell of the lattice of centres that holds C) that see a
// face q does the face lie `behind` q's plane at C (its own depth at C: the mean of its
// corners' interpolants) while its depth runs against q's on screen (their gradients' dot
// product < 0). Near an outline the near and far sheets fold over each other, the near one
// going away from the eye towards the outline and the far one coming towards it: a face of
// the far sheet holds no centre, its centroid's pixel centre may lie past the outline
// (background, or a surface further back), and the near sheet that hides it owns the centres
// on the other side of the cell: (2) hides it. A face of the near sheet lies behind a
// neighbour's plane by the surface's bending, its depth running with the neighbour's.
// (2) is asked only where (1) passes, the four centres at once (hidden_by_cell): at a million
// faces and more nearly every face on the image is a candidate, and the gathers of the seen
// faces' corners are most of the test's time. `corners`: each mesh face's corners by mesh index.
// With `marked` (ONLY_VISIBLE's second pass) every kept face is one the first pass counted,
// having passed this test on the same final keys: its area is counted, untested.
INLINE void test_candidates(const __private KeptFaces *kept, __global const ulong *keys,
                            __global const double *camera, const int orthographic,
                            __global const uint *corners, __global const Projected *projected,
                            const int width, const int height, const int stride,
                            __global uint *counts, const int marked)
{
    if (marked) {
        for (uint i = 0; i < kept->tested; ++i)
            counts[kept->kept[i].face] = SUBPIXEL_FLAG | kept->kept[i].area2;
        return;
    }
    const double scale = camera[12], b = camera[14];
    for (uint i = 0; i < kept->tested; ++i) {
        const Candidate c = kept->kept[i];
        const ulong key = keys[c.pixel_or_held];
        const uint nearness = (uint)(key >> 32);
        const double resolved = orthographic ? as_float(nearness) : as_float(~nearness);
        if (key != EMPTY_KEY && behind(c.depth, resolved, scale, b, orthographic) > 0.0)
            continue;                            // (1) hides it: its count word stays 0
        __global const uint *of = corners + 3 * (size_t)c.face;
        const Projected pa = projected[of[0]], pb = projected[of[1]], pc = projected[of[2]];
        const long X3 = (long)pa.screen.x + pb.screen.x + pc.screen.x;   // 3 x the centroid,
        const long Y3 = (long)pa.screen.y + pb.screen.y + pc.screen.y;   // >= 0 on the image
        const double own = ((pa.depth + pb.depth) + pc.depth) / 3.0;
        double4 gx, gy;
        plane_gradients(pa.screen.x, pa.screen.y, pb.screen.x, pb.screen.y, pc.screen.x,
                        pc.screen.y, pa.depth, pb.depth, pc.depth, &gx, &gy);
        const int x0 = (int)((X3 + 3 * HALF_PIXEL) / (3 * SUBPIXEL)) - 1;  // centres at or
        const int y0 = (int)((Y3 + 3 * HALF_PIXEL) / (3 * SUBPIXEL)) - 1;  // left of / above C
        const int4 xs = x0 + (int4)(0, 1, 0, 1), ys = y0 + (int4)(0, 0, 1, 1);
        const int4 inside = (xs >= 0) & (ys >= 0) & (xs < width) & (ys < height);
        if (!hidden_by_cell(keys, inside ? key_indices(xs, ys, stride) : (int4)0, inside, corners,
                            projected, X3, Y3, own, (double2)(gx.x, gy.x), scale, b,
                            orthographic))
            counts[c.face] = SUBPIXEL_FLAG | c.area2;
    }
}

// Once the view's centres are counted, the kept faces that hold pixel centres count their area
// times the share of those centres they won, area2 x won / held in whole units of the count
// word, rounded up: a face that won a centre never reads 0 (ONLY_VISIBLE's marks keep it).
INLINE void share_areas(const __private KeptFaces *kept, __global uint *counts)
{
    for (uint i = kept->capacity - kept->shared; i < kept->capacity; ++i) {
        const Candidate c = kept->kept[i];
        const uint won = counts[c.face], held = c.pixel_or_held;
        uint word = won == held ? SUBPIXEL_FLAG | c.area2 : 0;   // all won, or none (0)
        if (won != 0 && won != held)                           // partly hidden: rare
            word = SUBPIXEL_FLAG | (uint)(((ulong)c.area2 * won + held - 1) / held);
        counts[c.face] = word;
    }
}

// Per-face pixel counts of the marked tiles; their keys and marks are cleared. With
// ITEM_FACES every pixel's face (or NO_FACE) is written to items, with ITEM_KEYS its resolved
// (depth, face) key (EMPTY_KEY for background), as ulongs. A background pixel adds 0 to face
// 0's count rather than branching: the face seen changes too often for a branch to be predicted.
#define ITEM_FACES 1
#define ITEM_KEYS 2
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
        const int x1 = SMALLER(x0 + TILE, width), y1 = SMALLER(y0 + TILE, height);
        for (int y = y0; y < y1; ++y)
            for (int x = x0; x < x1; ++x) {
                __global ulong *key = keys + key_index(x, y, stride);
                const ulong resolved = marked ? *key : EMPTY_KEY;
                const uint o = (uint)resolved;   // an empty key reads NO_FACE
                if (write_items == ITEM_FACES) items[y * width + x] = o;
                if (write_items == ITEM_KEYS) ((__global ulong *)items)[y * width + x] = resolved;
                if (!marked) continue;
                *key = EMPTY_KEY;
                const bool seen = o != NO_FACE;
                counts[seen ? o : 0] += seen;
            }
    }
}

// a(v, o) of a count word, in double, exactly as the host's counts hold it: a pixel count, or
// with SUBPIXEL_FLAG an area in pixels (its low bits times 2^-AREA2_BITS), rounded to float32
// where `float_counts` (host dtype float32), else exact (uint32 or float64).
INLINE double count_value(const uint word, const int float_counts)
{
    const uint low = word & ~SUBPIXEL_FLAG;
    const double scale = (word & SUBPIXEL_FLAG) ? AREA_SCALE : 1.0;
    return (float_counts ? (double)(float)low : (double)low) * scale;
}

// The non-zero counts in face order as (face, count word) pairs, with float_counts the words
// as float32 counts (count_value's); returns how many, clears counts. With `visible`, the bit
// of each such face's walk position is set there, the others cleared.
INLINE uint compact_counts(__global uint *counts, const uint n_faces, const int float_counts,
                           __global uint *nonzero_faces, __global uint *nonzero_counts,
                           __global const uint *walk_positions, __global uint *visible)
{
    if (visible)
        for (uint word = 0; word < (n_faces + 31) / 32; ++word)
            visible[word] = 0;
    uint n = 0;
    for (uint o = 0; o < n_faces; ++o) {
        const uint word = counts[o];
        if (word == 0) continue;
        counts[o] = 0;
        nonzero_faces[n] = o;
        nonzero_counts[n] = float_counts ? as_uint((float)count_value(word, 1)) : word;
        ++n;
        if (visible) {
            const uint k = walk_positions[o];
            visible[k / 32] |= 1u << (k % 32);
        }
    }
    return n;
}

// In place of compaction, for the channel's second pass: sum_o a(v, o) per_face[o] over the
// view's faces in order, the sums weighted_view_sums (kernels/channel.cl) makes of the
// compacted counts, bit for bit; clears counts.
INLINE double2 weighted_sums(__global uint *counts, const uint n_faces, const int float_counts,
                             __global const double2 *per_face)
{
    double2 sum = 0.0;
    for (uint o = 0; o < n_faces; ++o) {
        const uint word = counts[o];
        if (word == 0) continue;
        counts[o] = 0;
        sum += count_value(word, float_counts) * per_face[o];
    }
    return sum;
}

// A few work-items (one per core) share a batch of views: each takes the next view from
// next_view until none is left, and owns one set of per-view scratch buffers: screen and depth
// per vertex, keys per pixel (all EMPTY_KEY), marks per tile and counts per face (all zero),
// which it leaves as it found them, and the kept sub-pixel faces. Outputs per view: its
// non-zero count words (nonzeros[view] of them, in face order, at [view][0..]: a pixel count,
// or SUBPIXEL_FLAG | twice the visible area of a face under 4 pixels; float32 counts with
// float_counts) and, with write_items, its item buffer (ITEM_FACES: uint faces, ITEM_KEYS:
// ulong (depth, face) keys, two words a pixel); or, given per_face, only its weighted_sums.
// Visibility: RECORD_VISIBLE writes each view's bits of the faces with a non-zero count, by walk
// position, into visible[view]; ONLY_VISIBLE rasterises only the faces whose bits are set there.
// Those faces alone give the same keys, so the same counts: a face whose count is zero holds
// the nearest key of no pixel, a kept face's test reads only the final keys (so the marked ones
// that hold no centre pass it again: they are counted untested), and the centres a kept face
// holds are its own geometry.
__kernel void rasterise_views(__global const double *vertices,      // [3][n_vertices]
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
                              __global uint *items,                 // [n_views][H][W][1 or 2]
                              const int subpixel,
                              __global Candidate *candidates,       // [workers][walked faces]
                              const int float_counts,
                              const int sum_views,
                              __global const double2 *per_face,     // [n_faces] if sum_views
                              __global double2 *view_sums,          // [n_views] if sum_views
                              __global const uint *walk_positions,  // [n_faces] of mesh faces
                              __global const uint *mesh_corners,    // [n_faces][3], mesh order
                              const int visibility,
                              __global uint *visible)               // [n_views][walked / 32]
{
    const size_t worker = get_global_id(0);
    const int tiles_x = (width + TILE - 1) / TILE, tiles_y = (height + TILE - 1) / TILE;
    __global Projected *own_projected = projected + worker * n_vertices;
    __global ulong *own_keys = keys + worker * key_buffer_keys(stride, height);
    __global uchar *own_marks = marks + worker * tiles_x * tiles_y;
    __global uint *own_counts = counts + worker * n_faces;
    const size_t walked_faces = (n_faces + LANES - 1) / LANES * LANES;   // padded to whole lanes
    __global Candidate *own_candidates = candidates + (subpixel ? worker * walked_faces : 0);
    for (size_t view; (view = atomic_inc(next_view)) < n_views;) {
        __global const double *camera = cameras + view * CAMERA_STRIDE;
        __global uint *own_visible = visible + view * ((walked_faces + 31) / 32);
        project_vertices(vertices, camera, n_vertices, width, height, orthographic,
                         own_projected, status);
        KeptFaces kept = {own_candidates, walked_faces, 0, 0};
        for (uint k = 0; k < n_faces; k += LANES) {      // faces are padded to whole lanes
            const uint wanted = visibility == ONLY_VISIBLE
                                ? (own_visible[k / 32] >> (k % 32)) & ((1u << LANES) - 1)
                                : (1u << LANES) - 1;
            FaceLanes f;
            if (wanted == 0
                || !setup_faces(faces, face_ids, flat, own_projected, k, wanted, width, height,
                                stride, tiles_x, orthographic, subpixel, &f))
                continue;
            rasterise_lanes(&f, orthographic, own_keys, stride, own_marks, tiles_x, &kept);
        }
        test_candidates(&kept, own_keys, camera, orthographic, mesh_corners,
                        own_projected, width, height, stride, own_counts,
                        visibility == ONLY_VISIBLE);
        resolve_tiles(own_keys, stride, own_marks, width, height, own_counts, write_items,
                      items + view * width * height * (write_items == ITEM_KEYS ? 2 : 1));
        share_areas(&kept, own_counts);
        if (sum_views)
            view_sums[view] = weighted_sums(own_counts, n_faces, float_counts, per_face);
        else
            nonzeros[view] = compact_counts(own_counts, n_faces, float_counts,
                                            nonzero_faces + view * n_faces,
                                            nonzero_counts + view * n_faces, walk_positions,
                                            visibility == RECORD_VISIBLE ? own_visible : 0);
    }
}
