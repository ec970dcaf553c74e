// Item-buffer rasteriser for vbao-mesh (SPEC section 3), in the stages of cudaraster:
//   project_vertices  -> vertex transform and snapping to the 1/256-pixel fixed-point grid
//   setup_triangles   -> per-view pixel bounding boxes, empty for degenerate or off-screen faces
//   bin_count         -> how many triangles touch each screen tile
//   bin_scatter       -> triangle ids per tile (host computes offsets by prefix sum between them)
//   rasterise_tiles   -> one work-item per tile: fixed-point edge functions with a top-left rule,
//                        depth test on (depth, face) keys, per-face pixel counts and item buffer.
// Every kernel runs over (item, view-in-batch) so one launch covers many views.
// Coverage is exact integer arithmetic; depth is a double interpolated from the exact edge
// values and rounded to float, so ties resolve to the lower face index, bit for bit on every run.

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

// Fine rasterisation works on LANES pixels of a row at once, in OpenCL vector types.
#define LANES 8
#define VECTOR(type) type##8
#define CONVERT(type, x) convert_##type##8(x)
#define AS(type, x) as_##type##8(x)
#define VLOAD vload8
#define VSTORE vstore8
typedef VECTOR(long) longv;
typedef VECTOR(ulong) ulongv;
typedef VECTOR(uint) uintv;
typedef VECTOR(float) floatv;
#define LANE ((longv)(0, 1, 2, 3, 4, 5, 6, 7))

// status bit set when a vertex lies behind a camera or outside the guard band
#define STATUS_OUT_OF_RANGE 1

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
    screen[out] = (int2)((int)rint(sx * SUBPIXEL), (int)rint(sy * SUBPIXEL));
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

__kernel void setup_triangles(__global const uint *faces,         // [n_faces][3]
                              __global const uchar *flat,         // [n_faces]
                              __global const int2 *screen,        // [views][n_vertices]
                              const uint n_faces, const uint n_vertices,
                              const int width, const int height,
                              __global short4 *bbox)              // [views][n_faces] pixels, inclusive
{
    const uint o = get_global_id(0);
    const uint view = get_global_id(1);
    if (o >= n_faces) return;
    __global const int2 *s = screen + (size_t)view * n_vertices;
    const uint ia = faces[3 * (size_t)o], ib = faces[3 * (size_t)o + 1], ic = faces[3 * (size_t)o + 2];
    const int2 a = s[ia], b = s[ib], c = s[ic];
    const long area2 = (long)(b.x - a.x) * (c.y - a.y) - (long)(b.y - a.y) * (c.x - a.x);
    const int x0 = first_pixel(min(a.x, min(b.x, c.x)));
    const int y0 = first_pixel(min(a.y, min(b.y, c.y)));
    const int x1 = min(width - 1, last_pixel(max(a.x, max(b.x, c.x))));
    const int y1 = min(height - 1, last_pixel(max(a.y, max(b.y, c.y))));
    const bool empty = area2 == 0 || x0 > x1 || y0 > y1 || flat[o];
    bbox[(size_t)view * n_faces + o] = empty ? (short4)(1, 1, 0, 0)
                                             : (short4)(x0, y0, x1, y1);
}

__kernel void bin_count(__global const short4 *bbox,                // [views][n_faces]
                        const uint n_faces, const uint tiles_x, const uint tiles_y,
                        __global volatile uint *tile_count)         // [views][tiles_y][tiles_x]
{
    const uint o = get_global_id(0);
    const uint view = get_global_id(1);
    if (o >= n_faces) return;
    const short4 r = bbox[(size_t)view * n_faces + o];
    if (r.x > r.z) return;
    __global volatile uint *count = tile_count + (size_t)view * tiles_x * tiles_y;
    for (int ty = r.y / TILE; ty <= r.w / TILE; ++ty)
        for (int tx = r.x / TILE; tx <= r.z / TILE; ++tx)
            atomic_inc(&count[ty * tiles_x + tx]);
}

__kernel void bin_scatter(__global const short4 *bbox,              // [views][n_faces]
                          const uint n_faces, const uint tiles_x, const uint tiles_y,
                          __global const ulong *tile_start,         // [views * tiles + 1]
                          __global volatile uint *tile_fill,        // [views * tiles], zeroed
                          __global uint *tile_faces)                // [tile_start[last]]
{
    const uint o = get_global_id(0);
    const uint view = get_global_id(1);
    if (o >= n_faces) return;
    const short4 r = bbox[(size_t)view * n_faces + o];
    if (r.x > r.z) return;
    const size_t first = (size_t)view * tiles_x * tiles_y;
    for (int ty = r.y / TILE; ty <= r.w / TILE; ++ty)
        for (int tx = r.x / TILE; tx <= r.z / TILE; ++tx) {
            const size_t t = first + ty * tiles_x + tx;
            tile_faces[tile_start[t] + atomic_inc(&tile_fill[t])] = o;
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

__kernel void rasterise_tiles(__global const uint *faces,           // [n_faces][3]
                              __global const int2 *screen,          // [views][n_vertices]
                              __global const double *depth,         // [views][n_vertices]
                              __global const short4 *bbox,          // [views][n_faces]
                              __global const ulong *tile_start,     // [views * tiles + 1]
                              __global const uint *tile_faces,
                              const uint n_faces, const uint n_vertices,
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
    const int tile_x1 = min(tile_x0 + TILE, width) - 1;
    const int tile_y1 = min(tile_y0 + TILE, height) - 1;
    __global const int2 *s = screen + (size_t)view * n_vertices;
    __global const double *d = depth + (size_t)view * n_vertices;
    const size_t t = (size_t)view * tiles_x * tiles_y + tile;
    const ulong first = tile_start[t], end = tile_start[t + 1];
    if (first == end) {             // nothing binned here: background
        if (write_items)
            for (int y = tile_y0; y <= tile_y1; ++y)
                for (int x = tile_x0; x <= tile_x1; ++x)
                    items[((size_t)view * height + y) * width + x] = NO_FACE;
        return;
    }

    ulong key[TILE * TILE + LANES];  // LANES of slack: a masked span may run past the last row
    for (int k = 0; k < TILE * TILE + LANES; ++k) key[k] = EMPTY_KEY;

    for (ulong k = first; k < end; ++k) {
        const uint o = tile_faces[k];
        const short4 r = bbox[(size_t)view * n_faces + o];
        const int x0 = max((int)r.x, tile_x0), x1 = min((int)r.z, tile_x1);
        const int y0 = max((int)r.y, tile_y0), y1 = min((int)r.w, tile_y1);
        const uint ia = faces[3 * (size_t)o];
        uint ib = faces[3 * (size_t)o + 1], ic = faces[3 * (size_t)o + 2];
        int2 a = s[ia], b = s[ib], c = s[ic];
        long area2 = (long)(b.x - a.x) * (c.y - a.y) - (long)(b.y - a.y) * (c.x - a.x);
        if (area2 < 0) {            // two-sided: reorder so the interior is on the positive side
            const int2 sw = b; b = c; c = sw;
            const uint iw = ib; ib = ic; ic = iw;
            area2 = -area2;
        }
        const double da = d[ia], db = d[ib], dc = d[ic];
        const double inverse_area = 1.0 / (double)area2;
        const long bias0 = edge_bias(c.x - b.x, c.y - b.y);
        const long bias1 = edge_bias(a.x - c.x, a.y - c.y);
        const long bias2 = edge_bias(b.x - a.x, b.y - a.y);
        const long step0 = -(long)(c.y - b.y) * SUBPIXEL;
        const long step1 = -(long)(a.y - c.y) * SUBPIXEL;
        const long step2 = -(long)(b.y - a.y) * SUBPIXEL;
        const long X = (long)x0 * SUBPIXEL + HALF_PIXEL;
        for (int y = y0; y <= y1; ++y) {
            const long Y = (long)y * SUBPIXEL + HALF_PIXEL;
            long e0 = edge_value(b, c, X, Y);
            long e1 = edge_value(c, a, X, Y);
            long e2 = edge_value(a, b, X, Y);
            // LANES pixels of the row at a time; lanes past x1 are masked out
            for (int x = x0; x <= x1; x += LANES) {
                const longv E0 = e0 + LANE * step0, E1 = e1 + LANE * step1, E2 = e2 + LANE * step2;
                e0 += LANES * step0; e1 += LANES * step1; e2 += LANES * step2;
                const longv inside = (E0 >= bias0) & (E1 >= bias1) & (E2 >= bias2)
                                     & ((longv)(x1 - x) >= LANE);
                if (!any(inside)) continue;
                // depth interpolant at the pixel centres: z (orthographic) or 1/z (perspective)
                const floatv w = CONVERT(float, (CONVERT(double, E0) * da + CONVERT(double, E1) * db
                                                 + CONVERT(double, E2) * dc) * inverse_area);
                const uintv nearness = orthographic ? AS(uint, w) : ~AS(uint, w);  // less: nearer
                const ulongv candidate = (CONVERT(ulong, nearness) << 32) | (ulong)o;
                __private ulong *row = key + (y - tile_y0) * TILE + (x - tile_x0);
                const ulongv old = VLOAD(0, row);
                VSTORE(select(old, min(old, candidate), inside), 0, row);
            }
        }
    }

    __global volatile uint *view_counts = counts + (size_t)view * n_faces;
    uint run_face = NO_FACE, run_length = 0;
    for (int y = tile_y0; y <= tile_y1; ++y)
        for (int x = tile_x0; x <= tile_x1; ++x) {
            const ulong k = key[(y - tile_y0) * TILE + (x - tile_x0)];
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
