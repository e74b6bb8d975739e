/*
 * 2-D geometry for the whole project. Convention: all core geometry is SI — metres
 * for x, y and radians for angles — so the fields are plain x, y, theta rather than
 * carrying a unit suffix on every one of thousands of uses (STYLE.md's unit rule is
 * kept everywhere else: range_m, timeout_ms, ...).
 *
 * A pose (x, y, theta) maps a point p given in its own frame to the parent frame:
 * parent = R(theta) p + (x, y). Composition a (+) b is "b expressed in a's frame, then
 * a": pose_compose(a, b) maps b's frame into a's parent frame.
 */
#ifndef NBV_GEOM_H
#define NBV_GEOM_H

#include <stdbool.h>

#define GEOM_PI 3.14159265358979323846

struct vec2 {
	double x, y; /* m */
};

struct pose2 {
	double x, y;  /* m */
	double theta; /* rad, normalised to (-pi, pi] by the functions below */
};

/* theta wrapped to (-pi, pi]. Bounded: uses remainder(), no loops. */
double geom_angle_norm(double theta_rad);
/* Smallest signed difference a - b, in (-pi, pi]. */
double geom_angle_diff(double a_rad, double b_rad);
double geom_deg2rad(double deg);
double geom_rad2deg(double rad);

struct pose2 pose_identity(void);
struct pose2 pose_make(double x, double y, double theta);
/* a (+) b */
struct pose2 pose_compose(struct pose2 a, struct pose2 b);
/* (-) a, so that pose_compose(a, pose_inverse(a)) is the identity. */
struct pose2 pose_inverse(struct pose2 a);
/* The pose of b in a's frame: (-) a (+) b. */
struct pose2 pose_between(struct pose2 a, struct pose2 b);
/* Map point p from the pose's frame to the parent frame. */
struct vec2 pose_apply(struct pose2 a, struct vec2 p);

static inline double vec2_dist2(struct vec2 a, struct vec2 b)
{
	double dx = a.x - b.x, dy = a.y - b.y;
	return dx * dx + dy * dy;
}
double vec2_dist(struct vec2 a, struct vec2 b);
/* Squared distance from p to segment [a, b]. */
double geom_seg_dist2(struct vec2 p, struct vec2 a, struct vec2 b);
/* Intersection parameter t in [0,1] of ray o + t*(d) with segment [a,b]; false if none. */
bool geom_ray_seg(struct vec2 o, struct vec2 d, struct vec2 a, struct vec2 b, double *t);

/* Inverse of a 3 x 3 matrix (cofactors); false when it is singular (determinant below
 * 1e-15 of its diagonal scale cubed) or not finite. out may not alias m. */
bool geom_inv3(double m[3][3], double out[3][3]);

/* Eigen-decomposition of a symmetric 3 x 3 matrix (cyclic Jacobi, bounded sweeps):
 * a = v diag(l) v^T, the eigenvectors in v's columns; v may be NULL (values only). */
void geom_eig3(double a[3][3], double l[3], double v[3][3]);

#endif
