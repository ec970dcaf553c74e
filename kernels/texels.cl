// The texel channel (SPEC section 7) over a batch of views, for vbao_mesh/engine/texels.py.
// A texel t is a surface point x_t of face o_t (geometric normal n_t), in the bounding
// sphere's frame. For each view of the batch, in view order, the texel's visibility is tested
// against the view's resolved (depth, face) keys, which rasterise_views (kernels/coverage.cl)
// exported in the pass that counted the view, and its projected area per unit of surface,
// g_v(t), is added into the texel's two running sums:
//   sums[t] += (t(v) g, t(v) g (log2 g - log2 a_v))   where vis_v(t) = 1 and g > 0,
// with t(v) = 1 (p(v) by area) or w_v / a_v (importances), 0 for a view that sees nothing.
// Under measure="visibility" (section 5's last bullet) add_texel_visibility_views also adds,
// for every view with d = n_t . e_v != 0 (e_v the unit vector from x_t to the eye, u_v =
// -forward orthographic), into four more running sums per texel:
//   visibility[t] += (|d| vis, |d|, 0, 0) where d > 0 (the normal's side), (0, 0, |d| vis, |d|)
// where d < 0, vis = vis_v(t) in {0, 1} (0 off the image and in a view that sees nothing);
// engine/texels.py takes the side of the texel's face's open side. Both kernels are one body
// inlined with the choice a constant: the PMI kernel is the PMI loop alone, and both add U
// and W alike, bit for bit.
// Each texel adds its views in view order, batch after batch: the same bits however the views
// are batched and whatever the number of cores.
//
// Visibility, the test docs/conventions.md states: P is the pixel that holds x_t's projection
// (off the image: not visible), z_t the view depth of x_t, and the face o_P that P resolved at
// depth z_s. x_t is visible when P shows the background, or when both
//   (a) the plane of o_t, met by the ray through P's centre at depth z_f, is at most a pixel's
//       footprint behind P's surface: 0 < z_f <= z_s (1 + 1 / s) in perspective,
//       z_f <= z_s + 1 / s orthographic (the test section 3 gives faces smaller than a pixel),
//   (b) x_t is at most a footprint behind the plane of o_P, met by the ray through x_t at depth
//       z_P: z_t <= z_P (1 + 1 / s) (z_P > 0), z_t <= z_P + 1 / s orthographic,
// s the camera's scale (z / s, or 1 / s, is a pixel's footprint at depth z). Where o_t owns P
// both hold exactly; a neighbour of the same surface that owns P shares its plane to first
// order, and creases up to about 45 degrees stay within a footprint over P's 0.71 pixels;
// each of (a) and (b) alone would let a face seen edge-on (its plane's depth changes fast on
// screen) through, behind a wall, and together they do not. In the depth interpolants d of
// the keys, with the camera's constants a and b: z = a b / (d + b) in perspective,
// z = d / b + a orthographic.

#pragma OPENCL EXTENSION cl_khr_fp64 : enable
#pragma OPENCL FP_CONTRACT OFF

#define CAMERA_STRIDE 16        // doubles per camera: eye, right, up, forward (xyz), scale, a, b
#define EMPTY_KEY 0xFFFFFFFFFFFFFFFFul
#define INLINE static inline __attribute__((always_inline))

// log2 x for a positive, finite, normal x, inline (PoCL calls its log2 out of line, which was
// half of this kernel's time): x = m 2^e with m in [sqrt(1/2), sqrt(2)), and
// ln m = 2 atanh(t) = 2 (t + t^3 / 3 + ... + t^21 / 21), t = (m - 1) / (m + 1), |t| < 0.1716,
// whose first term left out is below 2^-55 of the sum: within a few units in the last place.
INLINE double log2_positive(const double x)
{
    const long bits = as_long(x);
    const int e = (int)((bits >> 52) & 0x7ff) - 1023;
    const double m = as_double((bits & 0x000fffffffffffffL) | 0x3ff0000000000000L);
    const bool high = m > 1.4142135623730951;
    const double mantissa = high ? 0.5 * m : m;
    const double t = (mantissa - 1.0) / (mantissa + 1.0);
    const double z = t * t;
    double series = 1.0 / 21.0;
    series = series * z + 1.0 / 19.0;
    series = series * z + 1.0 / 17.0;
    series = series * z + 1.0 / 15.0;
    series = series * z + 1.0 / 13.0;
    series = series * z + 1.0 / 11.0;
    series = series * z + 1.0 / 9.0;
    series = series * z + 1.0 / 7.0;
    series = series * z + 1.0 / 5.0;
    series = series * z + 1.0 / 3.0;
    series = series * z + 1.0;
    return (e + (high ? 1 : 0)) + 2.0 * t * series * 1.4426950408889634;   // log2(e)
}

// The view depth at which the plane n . q = c meets the ray from `origin` along `direction`
// (whose component along the view axis is 1): infinite or NaN where the ray runs along it.
INLINE double plane_depth(const double3 n, const double c, const double3 origin,
                                 const double3 direction)
{
    return (c - dot(n, origin)) / dot(n, direction);
}

// d = n . e_v for the point x (relative to the eye: p = x - eye), e_v the unit vector from x
// to the eye, or -forward orthographic.
INLINE double facing(const double3 n, const double3 p, const double3 forward,
                     const int orthographic)
{
    return dot(n, orthographic ? -forward : -p / sqrt(dot(p, p)));
}

// |d| on the side of the normal it is on: (d, 0) for d > 0, (0, -d) for d < 0, (0, 0) edge-on.
INLINE double2 on_its_side(const double d)
{
    return (double2)(d > 0.0 ? d : 0.0, d < 0.0 ? -d : 0.0);
}

// Texel t's sums over the batch's `views` views (the kernels below; `visibility` NULL and
// unread where `with_visibility` is false). The loop is the PMI map's alone; with the
// visibility, the views where x_t is visible add |d| into `seen` (per side: normal's, other)
// where they add g, and a second loop, which reads no keys, adds every view's |d| into
// `weights`; visibility[t] holds (seen.x, weights.x, seen.y, weights.y).
INLINE void texel_views(__global const double *points, __global const uint *texel_faces,
                        __global const double4 *planes, const uint n_texels,
                        __global const double *cameras, __global const double2 *view_terms,
                        const uint views, __global const ulong *keys, const int width,
                        const int height, const int orthographic, __global double2 *sums,
                        __global double4 *visibility, const bool with_visibility)
{
    const size_t t = get_global_id(0);
    if (t >= n_texels) return;
    const double3 x = (double3)(points[t], points[n_texels + t], points[2 * (size_t)n_texels + t]);
    const double4 own = planes[texel_faces[t]];
    const double3 n = own.xyz;
    double2 sum = sums[t];
    const double4 before = with_visibility ? visibility[t] : (double4)(0.0);
    double2 seen = before.xz, weights = before.yw;
    for (uint v = 0; v < views; ++v) {
        const double weight = view_terms[v].x;
        if (weight == 0.0) continue;                 // a view that sees nothing
        __global const double *cam = cameras + v * CAMERA_STRIDE;
        const double3 eye = (double3)(cam[0], cam[1], cam[2]);
        const double3 right = (double3)(cam[3], cam[4], cam[5]);
        const double3 up = (double3)(cam[6], cam[7], cam[8]);
        const double3 forward = (double3)(cam[9], cam[10], cam[11]);
        const double scale = cam[12], a = cam[13], b = cam[14];
        const double3 p = x - eye;
        const double X = dot(p, right), Y = dot(p, up), Z = dot(p, forward);
        const double w = orthographic ? 1.0 : 1.0 / Z;
        const double sx = 0.5 * width + scale * (X * w), sy = 0.5 * height - scale * (Y * w);
        if (!(Z > 0.0 && sx >= 0.0 && sx < width && sy >= 0.0 && sy < height)) continue;
        const int i = (int)sx, j = (int)sy;          // floor: both are >= 0
        const ulong key = keys[((size_t)v * height + j) * width + i];
        bool visible = key == EMPTY_KEY;
        if (!visible) {
            // P's centre: x / z and y / z (perspective) or x and y (orthographic)
            const double cx = ((i + 0.5) - 0.5 * width) / scale;
            const double cy = (0.5 * height - (j + 0.5)) / scale;
            const double3 across = cx * right + cy * up;
            const uint nearness = (uint)(key >> 32);
            const double d_s = orthographic ? as_float(nearness) : as_float(~nearness);
            const double z_s = orthographic ? d_s / b + a : a * b / (d_s + b);
            const double4 resolved = planes[(uint)key];
            double z_f, z_p;
            if (orthographic) {
                z_f = plane_depth(n, own.w, eye + across, forward);
                z_p = Z + plane_depth(resolved.xyz, resolved.w, x, forward);
                visible = z_f <= z_s + 1.0 / scale && Z <= z_p + 1.0 / scale;
            } else {
                z_f = plane_depth(n, own.w, eye, forward + across);
                z_p = plane_depth(resolved.xyz, resolved.w, eye, p * w);
                visible = z_f > 0.0 && z_f <= z_s * (1.0 + 1.0 / scale)
                          && z_p > 0.0 && Z <= z_p * (1.0 + 1.0 / scale);
            }
        }
        if (!visible) continue;
        if (with_visibility) seen += on_its_side(facing(n, p, forward, orthographic));
        // g: |n . e| f^2 r / d^3 = |n . p| f^2 / Z^3 in perspective, |n . u_v| / p^2 = |n . d| s^2
        const double g = orthographic ? fabs(dot(n, forward)) * scale * scale
                                      : fabs(dot(n, p)) * scale * scale / (Z * Z * Z);
        if (!(g > 0.0)) continue;
        sum += weight * g * (double2)(1.0, log2_positive(g) - view_terms[v].y);
    }
    sums[t] = sum;
    if (!with_visibility) return;
    for (uint v = 0; v < views; ++v) {               // every view's weight, seen or not
        __global const double *cam = cameras + v * CAMERA_STRIDE;
        const double3 p = x - (double3)(cam[0], cam[1], cam[2]);
        weights += on_its_side(facing(n, p, (double3)(cam[9], cam[10], cam[11]), orthographic));
    }
    visibility[t] = (double4)(seen.x, weights.x, seen.y, weights.y);
}

// Work-item t: texel t's two sums over the batch's views (the PMI map).
__kernel void add_texel_views(__global const double *points,      // [3][n_texels] x_t, rows
                              __global const uint *texel_faces,   // [n_texels] o_t
                              __global const double4 *planes,     // [n_faces] unit n_o, n_o . x
                              const uint n_texels,
                              __global const double *cameras,     // [views][CAMERA_STRIDE]
                              __global const double2 *view_terms, // [views] (t(v), log2 a_v)
                              const uint views,
                              __global const ulong *keys,         // [views][height][width]
                              const int width, const int height, const int orthographic,
                              __global double2 *sums)             // [n_texels], added into
{
    texel_views(points, texel_faces, planes, n_texels, cameras, view_terms, views, keys, width,
                height, orthographic, sums, 0, false);
}

// Work-item t: texel t's two sums and its four formula (8) sums over the batch's views.
__kernel void add_texel_visibility_views(__global const double *points,
                                         __global const uint *texel_faces,
                                         __global const double4 *planes, const uint n_texels,
                                         __global const double *cameras,
                                         __global const double2 *view_terms, const uint views,
                                         __global const ulong *keys, const int width,
                                         const int height, const int orthographic,
                                         __global double2 *sums,       // [n_texels], added into
                                         __global double4 *visibility) // [n_texels], added into
{
    texel_views(points, texel_faces, planes, n_texels, cameras, view_terms, views, keys, width,
                height, orthographic, sums, visibility, true);
}
