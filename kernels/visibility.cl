// measure="visibility" (SPEC section 5): the paper's formula (8) estimated from the pixel counts,
// for vbao_mesh/engine/visibility.py. For a batch of consecutive views and each face o:
//   P(v, o), the pixels o would cover in view v if nothing occluded it: its projected triangle's
//     exact area, clipped to the image [0, W] x [0, H] (Sutherland-Hodgman), in double;
//   f(v, o) = min(1, a(v, o) / P(v, o)), its visible fraction (0 where P = 0);
//   w(v, o) = |n . e_v|, n the face's unit normal, e_v the unit vector from its centroid to the
//     eye (orthographic: towards the viewpoint, -forward), on the side of n the eye is on;
// and per side of the face (normal's side first), it adds sum_v a, sum_v w f and sum_v w into its
// six running sums. A view edge-on to the face (n . e_v = 0) adds to neither side. Each face's
// sums take the views in order, whatever the batches: the same bits however the views are cut.
// Cameras and vertices are in the bounding sphere's frame, as the rasteriser's (raster.py).

#pragma OPENCL EXTENSION cl_khr_fp64 : enable
#pragma OPENCL FP_CONTRACT OFF

#define CAMERA_STRIDE 16        // doubles per camera: eye, right, up, forward (xyz), scale, a, b
#define MOST_CORNERS 8          // a triangle clipped by a rectangle keeps at most 7 corners
#define SIDE_SUMS 3             // per side of a face: sum a, sum w f, sum w

// Twice the signed area of the triangle p, q, r.
static inline double cross2(const double2 p, const double2 q, const double2 r)
{
    return (q.x - p.x) * (r.y - p.y) - (q.y - p.y) * (r.x - p.x);
}

// The corners of polygon[0..n) on the kept side of the line coordinate `axis` = bound (kept:
// >= bound when `above`, else <=), in order, into clipped; returns how many.
static int clip_polygon(const double2 *polygon, const int n, const int axis, const double bound,
                        const int above, double2 *clipped)
{
    int kept = 0;
    for (int i = 0; i < n; ++i) {
        const double2 current = polygon[i], previous = polygon[(i + n - 1) % n];
        const double c = axis ? current.y : current.x, p = axis ? previous.y : previous.x;
        const int current_in = above ? c >= bound : c <= bound;
        const int previous_in = above ? p >= bound : p <= bound;
        if (current_in != previous_in) {
            const double t = (bound - p) / (c - p);
            double2 crossing = previous + t * (current - previous);
            if (axis) crossing.y = bound; else crossing.x = bound;
            clipped[kept++] = crossing;
        }
        if (current_in) clipped[kept++] = current;
    }
    return kept;
}

// Area in pixels of the triangle a, b, c (screen coordinates) clipped to [0, width] x [0, height].
static double clipped_area(const double2 a, const double2 b, const double2 c, const double width,
                           const double height)
{
    const double2 low = fmin(fmin(a, b), c), high = fmax(fmax(a, b), c);
    if (low.x >= 0.0 && low.y >= 0.0 && high.x <= width && high.y <= height)
        return 0.5 * fabs(cross2(a, b, c));
    if (high.x <= 0.0 || high.y <= 0.0 || low.x >= width || low.y >= height)
        return 0.0;
    double2 polygon[MOST_CORNERS] = {a, b, c}, clipped[MOST_CORNERS];
    int n = 3;
    n = clip_polygon(polygon, n, 0, 0.0, 1, clipped);
    n = clip_polygon(clipped, n, 0, width, 0, polygon);
    n = clip_polygon(polygon, n, 1, 0.0, 1, clipped);
    n = clip_polygon(clipped, n, 1, height, 0, polygon);
    double twice = 0.0;
    for (int i = 1; i + 1 < n; ++i)
        twice += cross2(polygon[0], polygon[i], polygon[i + 1]);
    return 0.5 * fabs(twice);
}

// Screen position in pixels (x from the left, y from the top) of point p, as the rasteriser's
// project_vertices computes it before snapping.
static inline double2 on_screen(const double3 p, __global const double *cam, const int width,
                                const int height, const int orthographic)
{
    const double3 q = p - (double3)(cam[0], cam[1], cam[2]);
    const double x = q.x * cam[3] + q.y * cam[4] + q.z * cam[5];
    const double y = q.x * cam[6] + q.y * cam[7] + q.z * cam[8];
    const double z = q.x * cam[9] + q.y * cam[10] + q.z * cam[11];
    const double w = orthographic ? 1.0 : 1.0 / z;
    return (double2)(0.5 * width + cam[12] * (x * w), 0.5 * height - cam[12] * (y * w));
}

static inline double3 corner(__global const double *vertices, const uint i)
{
    return (double3)(vertices[3 * (size_t)i], vertices[3 * (size_t)i + 1],
                     vertices[3 * (size_t)i + 2]);
}

// Work-item o: face o over the batch's views. Its counts come as a column of the batch in CSC
// form: rows[starts[o] .. starts[o + 1]) are the views (ascending) where a(v, o) = counts[k] > 0,
// and areas[k] receives P(v, o) there.
__kernel void visibility_sums(__global const double *vertices,   // [n_vertices][3]
                              __global const uint *faces,        // [n_faces][3]
                              const uint n_faces,
                              __global const double *cameras,    // [views][CAMERA_STRIDE]
                              const uint views, const int width, const int height,
                              const int orthographic,
                              __global const ulong *starts,      // [n_faces + 1]
                              __global const uint *rows,         // [non-zeros]
                              __global const double *counts,     // [non-zeros]
                              __global double *areas,            // [non-zeros]
                              __global double *sums)             // [n_faces][2][SIDE_SUMS], +=
{
    const uint o = get_global_id(0);
    if (o >= n_faces) return;
    const double3 a = corner(vertices, faces[3 * (size_t)o]);
    const double3 b = corner(vertices, faces[3 * (size_t)o + 1]);
    const double3 c = corner(vertices, faces[3 * (size_t)o + 2]);
    const double3 u = b - a, v = c - a;
    double3 n = (double3)(u.y * v.z - u.z * v.y, u.z * v.x - u.x * v.z, u.x * v.y - u.y * v.x);
    const double length = sqrt(n.x * n.x + n.y * n.y + n.z * n.z);
    n = length > 0.0 ? n / length : (double3)(0.0);   // no area: faces no side, adds nothing
    const double3 centroid = (a + b + c) / 3.0;
    __global double *face = sums + 2 * SIDE_SUMS * (size_t)o;
    double sum[2 * SIDE_SUMS];
    for (int i = 0; i < 2 * SIDE_SUMS; ++i) sum[i] = face[i];
    ulong k = starts[o];
    const ulong end = starts[o + 1];
    for (uint view = 0; view < views; ++view) {
        __global const double *cam = cameras + (size_t)view * CAMERA_STRIDE;
        double3 e = orthographic ? -(double3)(cam[9], cam[10], cam[11])
                                 : (double3)(cam[0], cam[1], cam[2]) - centroid;
        if (!orthographic) e /= sqrt(e.x * e.x + e.y * e.y + e.z * e.z);
        const double facing = n.x * e.x + n.y * e.y + n.z * e.z;
        double seen = 0.0, fraction = 0.0;
        if (k < end && rows[k] == view) {
            seen = counts[k];
            const double area = clipped_area(on_screen(a, cam, width, height, orthographic),
                                             on_screen(b, cam, width, height, orthographic),
                                             on_screen(c, cam, width, height, orthographic),
                                             (double)width, (double)height);
            areas[k++] = area;
            fraction = area > 0.0 ? fmin(1.0, seen / area) : 0.0;
        }
        if (facing != 0.0) {
            const int side = facing > 0.0 ? 0 : SIDE_SUMS;
            const double weight = fabs(facing);
            sum[side] += seen;
            sum[side + 1] += weight * fraction;
            sum[side + 2] += weight;
        }
    }
    for (int i = 0; i < 2 * SIDE_SUMS; ++i) face[i] = sum[i];
}
