// The viewpoint channel's sums over sparse counts a(v, o) (SPEC section 4), one pass over a
// block's non-zeros, for vbao_mesh/engine/channel.py. A block is B consecutive views in CSR
// form: per view its non-zeros (face index, count), faces in increasing order. Every sum runs
// in a fixed order, whatever the number of cores: per face over the views in order, per view
// over its faces in order, and a view's sums over FACE_RANGE face ranges, range by range.

#pragma OPENCL EXTENSION cl_khr_fp64 : enable
#pragma OPENCL FP_CONTRACT OFF

// First position in sorted indices[first..last) holding a face >= o.
static inline ulong lower_bound(__global const uint *indices, ulong first, ulong last,
                                const uint o)
{
    while (first < last) {
        const ulong middle = first + (last - first) / 2;
        if (indices[middle] < o) first = middle + 1;
        else last = middle;
    }
    return first;
}

// Work-item r takes faces r * face_range .. (r + 1) * face_range - 1 of a block of `views`
// views. Per view v, with t(v) and t(v) log2 a_v given: faces[o] += (t a, t log2(a_v) a,
// t a log2 a) for each of its faces o there, and partials[r][v] = the range's sum of a log2 a.
__kernel void add_block_sums(__global const double *counts,      // [non-zeros] a
                             __global const double *a_log_a,     // [non-zeros] a log2 a
                             __global const uint *indices,       // [non-zeros] faces, sorted per view
                             __global const ulong *indptr,       // [views + 1]
                             const uint views, const uint n_faces, const uint face_range,
                             __global const double *t,           // [views]
                             __global const double *t_log_a_v,   // [views]
                             __global double *faces,             // [n_faces][3], added into
                             __global double *partials)          // [ranges][views]
{
    const uint r = get_global_id(0);
    const uint first_face = r * face_range;
    if (first_face >= n_faces) return;
    const uint end_face = min(n_faces - first_face, face_range) + first_face;
    for (uint v = 0; v < views; ++v) {
        const ulong first = lower_bound(indices, indptr[v], indptr[v + 1], first_face);
        const ulong last = lower_bound(indices, first, indptr[v + 1], end_face);
        const double weight = t[v], log_weight = t_log_a_v[v];
        double sum_a_log_a = 0.0;
        for (ulong k = first; k < last; ++k) {
            __global double *sums = faces + 3 * (size_t)indices[k];
            const double a = counts[k];
            sums[0] += weight * a;
            sums[1] += log_weight * a;
            sums[2] += weight * a_log_a[k];
            sum_a_log_a += a_log_a[k];
        }
        partials[(size_t)r * views + v] = sum_a_log_a;
    }
}

// Work-item v: sums[v] = (sum_o a(v, o) per_face[o][0], sum_o a(v, o) per_face[o][1]), over its
// faces in order.
__kernel void weighted_view_sums(__global const double *counts,   // [non-zeros]
                                 __global const uint *indices,    // [non-zeros]
                                 __global const ulong *indptr,    // [views + 1]
                                 const uint views,
                                 __global const double2 *per_face,  // [n_faces]
                                 __global double2 *sums)          // [views]
{
    const uint v = get_global_id(0);
    if (v >= views) return;
    double2 sum = 0.0;
    for (ulong k = indptr[v]; k < indptr[v + 1]; ++k)
        sum += counts[k] * per_face[indices[k]];
    sums[v] = sum;
}
