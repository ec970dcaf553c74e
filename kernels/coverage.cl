// Item-buffer rasteriser for vbao-mesh (SPEC section 3), in the stages of cudaraster:
//   flag_flat_faces   -> once per mesh: faces of zero area in space cover nothing
//   project_vertices  -> vertex transform and snapping to the 1/256-pixel fixed-point grid
//   setup_triangles   -> per view, each triangle's record: oriented corners, pixel bounding box
//                        (empty for degenerate or off-screen faces) and depth plane
//   bin_count         -> how many triangles touch each 16 x 16 screen tile
//   bin_scatter       -> the records copied into per-tile lists (the host computes the lists'
//                        offsets by a prefix sum between the two binning passes)
//   rasterise_tiles   -> one work-item per tile: 4 x 4 pixel blocks in vector lanes, fixed-point
//                        edge functions with a top-left rule, a depth test on (depth, face) keys,
//                        per-face pixel counts and, when asked, the item buffer.
// Each launch covers a batch of views: projection, setup and fine rasterisation run over
// (item, view), binning over views (one work-item walks one view's faces in order).
// Coverage is exact integer arithmetic; depth is a double plane evaluated at pixel centres and
// rounded to float, and equal depths go to the lower face index, bit for bit on every run.

#pragma OPENCL EXTENSION cl_khr_fp64 : enable
#pragma OPENCL FP_CONTRACT OFF

#define SUBPIXEL 256            // 8 sub-pixel bits
#define HALF_PIXEL 128          // pixel centres sit at (i + 0.5) pixels
#define GUARD_BAND 524288.0     // |screen coordinate| limit in pixels, keeps edge products in 64 bits
#define CAMERA_STRIDE 16        // doubles per camera: eye, right, up, forward (xyz each), scale
#define NO_FACE 0xFFFFFFFFu
#define EMPTY_KEY 0xFFFFFFFFFFFFFFFFul

#ifndef TILE
#define TILE 16
#endif

// Fine rasterisation covers a triangle's pixels in BLOCK x BLOCK blocks, one lane per pixel,
// in OpenCL vector types: lane i is pixel (i % BLOCK, i / BLOCK) of the block.
#define BLOCK 4
#define KEY_STRIDE (TILE + BLOCK)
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

inline void update_block_row(__private ulong *row, const ulong4 candidate, const long4 inside)
{
    __private unaligned_ulong4 *keys = (__private unaligned_ulong4 *)row;
    const ulong4 old = *keys;
    *keys = (inside & (candidate < old)) ? candidate : old;
}

// status bit set when a vertex lies behind a camera or outside the guard band
#define STATUS_OUT_OF_RANGE 1

// rint() for |x| < 2^51 without PoCL's out-of-line call: adding and removing 1.5 * 2^52 leaves
// the nearest integer, ties to even, in round-to-nearest arithmetic.
inline int round_half_even(const double x)
{
    const double shift = 6755399441055744.0;
    return (int)((x + shift) - shift);
}

// min and max, inline (PoCL calls its min and max builtins out of line)
inline int smaller(const int a, const int b) { return a < b ? a : b; }
inline int larger(const int a, const int b) { return a > b ? a : b; }

__kernel void project_vertices(__global const double *vertices,   // [n_vertices][3]
                               __global const double *cameras,    // [views][CAMERA_STRIDE]
                               const uint n_vertices,
                               const int width, const int height,
                               const int orthographic,
                               __global int2 *screen,              // [views][n_vertices] fixed point
                               __global double *depth,            // [views][n_vertices] 1/z or z
                               __global int *status)
{
    const uint i = get_global_id(0);
    const uint view = get_global_id(1);
    if (i >= n_vertices) return;
    __global const double *cam = cameras + (size_t)view * CAMERA_STRIDE;
    const double px = vertices[3 * (size_t)i] - cam[0];
    const double py = vertices[3 * (size_t)i + 1] - cam[1];
    const double pz = vertices[3 * (size_t)i + 2] - cam[2];
    const double x = px * cam[3] + py * cam[4] + pz * cam[5];
    const double y = px * cam[6] + py * cam[7] + pz * cam[8];
    const double z = px * cam[9] + py * cam[10] + pz * cam[11];
    const double scale = cam[12];
    double sx, sy;
    if (orthographic) {
        sx = 0.5 * width + scale * x;
        sy = 0.5 * height - scale * y;
    } else {
        sx = 0.5 * width + scale * (x / z);
        sy = 0.5 * height - scale * (y / z);
    }
    const size_t out = (size_t)view * n_vertices + i;
    if (!(z > 0.0) || !(fabs(sx) < GUARD_BAND) || !(fabs(sy) < GUARD_BAND)) {
        atomic_or(status, STATUS_OUT_OF_RANGE);
        screen[out] = (int2)(0, 0);
        depth[out] = 1.0;
        return;
    }
    screen[out] = (int2)(round_half_even(sx * SUBPIXEL), round_half_even(sy * SUBPIXEL));
    depth[out] = orthographic ? z : 1.0 / z;
}

// First pixel index whose centre is at or right of a fixed-point coordinate, clamped at 0.
inline int first_pixel(const int fixed)
{
    return fixed <= HALF_PIXEL ? 0 : (fixed - HALF_PIXEL + SUBPIXEL - 1) / SUBPIXEL;
}

// Last pixel index whose centre is at or left of a fixed-point coordinate (-1 if none).
inline int last_pixel(const int fixed)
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

// What fine rasterisation needs of one triangle in one view, in one 64-byte cache line.
typedef struct {
    int2 a, b, c;                // fixed-point corners, ordered so the interior is on the left
    short4 bbox;                 // covered pixel range, inclusive; x0 > x1 when empty
    double w_a, dw_dx, dw_dy;    // depth plane: w = (w_a + (Y - a.y) dw_dy) + (X - a.x) dw_dx
    uint face;                   // index in the mesh
    uint unused;
} Triangle;

__kernel void setup_triangles(__global const uint *faces,         // [n_faces][3]
                              __global const uchar *flat,         // [n_faces]
                              __global const int2 *screen,        // [views][n_vertices]
                              __global const double *depth,       // [views][n_vertices]
                              const uint n_faces, const uint n_vertices,
                              const int width, const int height,
                              __global short4 *bbox,              // [views][n_faces] for binning
                              __global Triangle *triangles)       // [views][n_faces]
{
    const uint o = get_global_id(0);
    const uint view = get_global_id(1);
    if (o >= n_faces) return;
    __global const int2 *s = screen + (size_t)view * n_vertices;
    __global const double *d = depth + (size_t)view * n_vertices;
    const uint ia = faces[3 * (size_t)o];
    uint ib = faces[3 * (size_t)o + 1], ic = faces[3 * (size_t)o + 2];
    int2 a = s[ia], b = s[ib], c = s[ic];
    long area2 = (long)(b.x - a.x) * (c.y - a.y) - (long)(b.y - a.y) * (c.x - a.x);
    const int x0 = first_pixel(smaller(a.x, smaller(b.x, c.x)));
    const int y0 = first_pixel(smaller(a.y, smaller(b.y, c.y)));
    const int x1 = smaller(width - 1, last_pixel(larger(a.x, larger(b.x, c.x))));
    const int y1 = smaller(height - 1, last_pixel(larger(a.y, larger(b.y, c.y))));
    const size_t out = (size_t)view * n_faces + o;
    if (area2 == 0 || x0 > x1 || y0 > y1 || flat[o]) {
        bbox[out] = (short4)(1, 1, 0, 0);
        return;
    }
    if (area2 < 0) {                // two-sided: reorder so the interior is on the positive side
        const int2 sw = b; b = c; c = sw;
        const uint iw = ib; ib = ic; ic = iw;
        area2 = -area2;
    }
    // depth interpolant, z (orthographic) or 1/z (perspective), as a plane over the screen
    const double da = d[ia], db = d[ib], dc = d[ic];
    Triangle t;
    t.a = a; t.b = b; t.c = c;
    t.bbox = (short4)(x0, y0, x1, y1);
    t.w_a = da;
    t.dw_dx = (-(double)(c.y - b.y) * da - (double)(a.y - c.y) * db
               - (double)(b.y - a.y) * dc) / (double)area2;
    t.dw_dy = ((double)(c.x - b.x) * da + (double)(a.x - c.x) * db
               + (double)(b.x - a.x) * dc) / (double)area2;
    t.face = o;
    t.unused = 0;
    bbox[out] = t.bbox;
    triangles[out] = t;
}

// Binning runs one work-item per view over all of its faces, in face order: no two threads
// touch the same tile counters (contended atomics cost more than the whole pass), and every
// tile's list comes out sorted by face index. The lists hold copies of the setup records, so
// fine rasterisation reads them in order instead of chasing face indices around memory.
__kernel void bin_count(__global const short4 *bbox,                // [views][n_faces]
                        const uint n_faces, const uint tiles_x, const uint tiles_y,
                        __global uint *tile_count)                  // [views][tiles_y][tiles_x]
{
    const uint view = get_global_id(0);
    __global const short4 *r = bbox + (size_t)view * n_faces;
    __global uint *count = tile_count + (size_t)view * tiles_x * tiles_y;
    for (uint o = 0; o < n_faces; ++o) {
        if (r[o].x > r[o].z) continue;
        for (int ty = r[o].y / TILE; ty <= r[o].w / TILE; ++ty)
            for (int tx = r[o].x / TILE; tx <= r[o].z / TILE; ++tx)
                ++count[ty * tiles_x + tx];
    }
}

__kernel void bin_scatter(__global const short4 *bbox,              // [views][n_faces]
                          __global const Triangle *triangles,       // [views][n_faces]
                          const uint n_faces, const uint tiles_x, const uint tiles_y,
                          __global const ulong *tile_start,         // [views * tiles + 1]
                          __global uint *tile_fill,                 // [views * tiles], zeroed
                          __global Triangle *binned)                // [tile_start[last]]
{
    const uint view = get_global_id(0);
    __global const short4 *r = bbox + (size_t)view * n_faces;
    __global const Triangle *t = triangles + (size_t)view * n_faces;
    const size_t first = (size_t)view * tiles_x * tiles_y;
    for (uint o = 0; o < n_faces; ++o) {
        if (r[o].x > r[o].z) continue;
        for (int ty = r[o].y / TILE; ty <= r[o].w / TILE; ++ty)
            for (int tx = r[o].x / TILE; tx <= r[o].z / TILE; ++tx) {
                const size_t tile = first + ty * tiles_x + tx;
                binned[tile_start[tile] + tile_fill[tile]++] = t[o];
            }
    }
}

// Top-left rule for an edge vector (dx, dy) with the interior on its positive side (y down):
// left edges run upwards, top edges run right. Exactly one of d and -d qualifies, so a pixel
// centre on a shared edge belongs to exactly one of the two faces.
inline long edge_bias(const int dx, const int dy)
{
    return (dy < 0 || (dy == 0 && dx > 0)) ? 0 : 1;
}

// Edge function of p -> q at fixed-point (X, Y): positive on the interior side.
inline long edge_value(const int2 p, const int2 q, const long X, const long Y)
{
    return (long)(q.x - p.x) * (Y - p.y) - (long)(q.y - p.y) * (X - p.x);
}

__kernel void rasterise_tiles(__global const Triangle *binned,    // per tile, in tile order
                              __global const ulong *tile_start,     // [views * tiles + 1]
                              const uint n_faces,
                              const int width, const int height,
                              const uint tiles_x, const uint tiles_y,
                              const int orthographic,
                              __global volatile uint *counts,       // [views][n_faces], zeroed
                              const int write_items,
                              __global uint *items)                 // [views][height][width]
{
    const uint tile = get_global_id(0);
    const uint view = get_global_id(1);
    if (tile >= tiles_x * tiles_y) return;
    const int tile_x0 = (tile % tiles_x) * TILE;
    const int tile_y0 = (tile / tiles_x) * TILE;
    const int tile_x1 = smaller(tile_x0 + TILE, width) - 1;
    const int tile_y1 = smaller(tile_y0 + TILE, height) - 1;
    const size_t t = (size_t)view * tiles_x * tiles_y + tile;
    const ulong first = tile_start[t], end = tile_start[t + 1];
    if (first == end) {             // nothing binned here: background
        if (write_items)
            for (int y = tile_y0; y <= tile_y1; ++y)
                for (int x = tile_x0; x <= tile_x1; ++x)
                    items[((size_t)view * height + y) * width + x] = NO_FACE;
        return;
    }

    ulong key[KEY_STRIDE * KEY_STRIDE];  // a block may reach past the tile: padding takes it
    for (int k = 0; k < KEY_STRIDE * KEY_STRIDE; ++k) key[k] = EMPTY_KEY;

    for (ulong k = first; k < end; ++k) {
        const Triangle tri = binned[k];
        const uint o = tri.face;
        const int2 a = tri.a, b = tri.b, c = tri.c;
        const int x0 = larger(tri.bbox.x, tile_x0), x1 = smaller(tri.bbox.z, tile_x1);
        const int y0 = larger(tri.bbox.y, tile_y0), y1 = smaller(tri.bbox.w, tile_y1);
        const double da = tri.w_a, dw_dx = tri.dw_dx, dw_dy = tri.dw_dy;
        const long bias0 = edge_bias(c.x - b.x, c.y - b.y);
        const long bias1 = edge_bias(a.x - c.x, a.y - c.y);
        const long bias2 = edge_bias(b.x - a.x, b.y - a.y);
        // edge functions across a block (dE/dX = p.y - q.y, dE/dY = q.x - p.x per pixel)
        const longv offset0 = (BLOCK_X * (long)(b.y - c.y) + BLOCK_Y * (long)(c.x - b.x)) * SUBPIXEL;
        const longv offset1 = (BLOCK_X * (long)(c.y - a.y) + BLOCK_Y * (long)(a.x - c.x)) * SUBPIXEL;
        const longv offset2 = (BLOCK_X * (long)(a.y - b.y) + BLOCK_Y * (long)(b.x - a.x)) * SUBPIXEL;
        for (int by = y0; by <= y1; by += BLOCK) {
            for (int bx = x0; bx <= x1; bx += BLOCK) {
                const int X = bx * SUBPIXEL + HALF_PIXEL, Y = by * SUBPIXEL + HALF_PIXEL;
                const longv inside = (edge_value(b, c, X, Y) + offset0 >= bias0)
                                     & (edge_value(c, a, X, Y) + offset1 >= bias1)
                                     & (edge_value(a, b, X, Y) + offset2 >= bias2)
                                     & (BLOCK_X <= (long)(x1 - bx)) & (BLOCK_Y <= (long)(y1 - by));
                // depth interpolant at each pixel centre: (w_a + dY dw_dy) + dX dw_dx
                const intv dX = (intv)(X - a.x) + INT_BLOCK_X * SUBPIXEL;
                const intv dY = (intv)(Y - a.y) + INT_BLOCK_Y * SUBPIXEL;
                const floatv w = CONVERT(float, (da + CONVERT(double, dY) * dw_dy)
                                                + CONVERT(double, dX) * dw_dx);
                const uintv nearness = orthographic ? AS(uint, w) : ~AS(uint, w);  // less: nearer
                const ulongv candidate = (CONVERT(ulong, nearness) << 32) | (ulong)o;
                __private ulong *block = key + (by - tile_y0) * KEY_STRIDE + (bx - tile_x0);
                update_block_row(block, candidate.s0123, inside.s0123);
                update_block_row(block + KEY_STRIDE, candidate.s4567, inside.s4567);
                update_block_row(block + 2 * KEY_STRIDE, candidate.s89ab, inside.s89ab);
                update_block_row(block + 3 * KEY_STRIDE, candidate.scdef, inside.scdef);
            }
        }
    }

    __global volatile uint *view_counts = counts + (size_t)view * n_faces;
    uint run_face = NO_FACE, run_length = 0;
    for (int y = tile_y0; y <= tile_y1; ++y)
        for (int x = tile_x0; x <= tile_x1; ++x) {
            const ulong k = key[(y - tile_y0) * KEY_STRIDE + (x - tile_x0)];
            const uint o = k == EMPTY_KEY ? NO_FACE : (uint)k;
            if (write_items)
                items[((size_t)view * height + y) * width + x] = o;
            if (o == run_face) { ++run_length; continue; }
            if (run_face != NO_FACE) atomic_add(&view_counts[run_face], run_length);
            run_face = o;
            run_length = 1;
        }
    if (run_face != NO_FACE) atomic_add(&view_counts[run_face], run_length);
}
