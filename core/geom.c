#include "core/geom.h"

#include <math.h>
#include <string.h>

double geom_angle_norm(double theta_rad)
{
	double r = remainder(theta_rad, 2.0 * GEOM_PI);
	return r <= -GEOM_PI ? r + 2.0 * GEOM_PI : r;
}

double geom_angle_diff(double a_rad, double b_rad)
{
	return geom_angle_norm(a_rad - b_rad);
}

double geom_deg2rad(double deg)
{
	return deg * (GEOM_PI / 180.0);
}

double geom_rad2deg(double rad)
{
	return rad * (180.0 / GEOM_PI);
}

struct pose2 pose_identity(void)
{
	struct pose2 p = {0.0, 0.0, 0.0};
	return p;
}

struct pose2 pose_make(double x, double y, double theta)
{
	struct pose2 p = {x, y, geom_angle_norm(theta)};
	return p;
}

struct pose2 pose_compose(struct pose2 a, struct pose2 b)
{
	double c = cos(a.theta), s = sin(a.theta);
	return pose_make(a.x + c * b.x - s * b.y, a.y + s * b.x + c * b.y, a.theta + b.theta);
}

struct pose2 pose_inverse(struct pose2 a)
{
	double c = cos(a.theta), s = sin(a.theta);
	return pose_make(-c * a.x - s * a.y, s * a.x - c * a.y, -a.theta);
}

struct pose2 pose_between(struct pose2 a, struct pose2 b)
{
	return pose_compose(pose_inverse(a), b);
}

struct vec2 pose_apply(struct pose2 a, struct vec2 p)
{
	double c = cos(a.theta), s = sin(a.theta);
	struct vec2 r = {a.x + c * p.x - s * p.y, a.y + s * p.x + c * p.y};
	return r;
}

double vec2_dist(struct vec2 a, struct vec2 b)
{
	return sqrt(vec2_dist2(a, b));
}

double geom_seg_dist2(struct vec2 p, struct vec2 a, struct vec2 b)
{
	double ux = b.x - a.x, uy = b.y - a.y;
	double l2 = ux * ux + uy * uy;
	double t = l2 > 0.0 ? ((p.x - a.x) * ux + (p.y - a.y) * uy) / l2 : 0.0;
	if (t < 0.0)
		t = 0.0;
	else if (t > 1.0)
		t = 1.0;
	struct vec2 q = {a.x + t * ux, a.y + t * uy};
	return vec2_dist2(p, q);
}

bool geom_ray_seg(struct vec2 o, struct vec2 d, struct vec2 a, struct vec2 b, double *t)
{
	double ex = b.x - a.x, ey = b.y - a.y;
	double den = d.x * ey - d.y * ex;
	if (fabs(den) < 1e-15)
		return false;
	double wx = a.x - o.x, wy = a.y - o.y;
	double tt = (wx * ey - wy * ex) / den;  /* along the ray */
	double u = (wx * d.y - wy * d.x) / den; /* along the segment */
	if (tt < 0.0 || tt > 1.0 || u < 0.0 || u > 1.0)
		return false;
	*t = tt;
	return true;
}

bool geom_inv3(double m[3][3], double out[3][3])
{
	double c00 = m[1][1] * m[2][2] - m[1][2] * m[2][1];
	double c01 = m[1][2] * m[2][0] - m[1][0] * m[2][2];
	double c02 = m[1][0] * m[2][1] - m[1][1] * m[2][0];
	double det = m[0][0] * c00 + m[0][1] * c01 + m[0][2] * c02;
	double scale = fabs(m[0][0]) + fabs(m[1][1]) + fabs(m[2][2]);
	if (!(fabs(det) > 1e-300) || !(fabs(det) > 1e-15 * scale * scale * scale))
		return false;
	double id = 1.0 / det;
	out[0][0] = c00 * id;
	out[1][0] = c01 * id;
	out[2][0] = c02 * id;
	out[0][1] = (m[0][2] * m[2][1] - m[0][1] * m[2][2]) * id;
	out[1][1] = (m[0][0] * m[2][2] - m[0][2] * m[2][0]) * id;
	out[2][1] = (m[0][1] * m[2][0] - m[0][0] * m[2][1]) * id;
	out[0][2] = (m[0][1] * m[1][2] - m[0][2] * m[1][1]) * id;
	out[1][2] = (m[0][2] * m[1][0] - m[0][0] * m[1][2]) * id;
	out[2][2] = (m[0][0] * m[1][1] - m[0][1] * m[1][0]) * id;
	return true;
}

#define GEOM_EIG_SWEEPS 16u /* cyclic Jacobi converges in ~5 for 3 x 3 */

void geom_eig3(double a_in[3][3], double l[3], double v[3][3])
{
	double a[3][3];
	memcpy(a, a_in, sizeof(a));
	for (int i = 0; i < 3 && v; i++)
		for (int j = 0; j < 3; j++)
			v[i][j] = i == j ? 1.0 : 0.0;
	for (unsigned sweep = 0; sweep < GEOM_EIG_SWEEPS; sweep++) {
		double off = fabs(a[0][1]) + fabs(a[0][2]) + fabs(a[1][2]);
		if (off < 1e-15 * (fabs(a[0][0]) + fabs(a[1][1]) + fabs(a[2][2])) + 1e-300)
			break;
		for (int p = 0; p < 2; p++) {
			for (int q = p + 1; q < 3; q++) {
				if (a[p][q] == 0.0)
					continue;
				double th = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
				double t =
					(th >= 0 ? 1.0 : -1.0) / (fabs(th) + sqrt(th * th + 1.0));
				double c = 1.0 / sqrt(t * t + 1.0), sn = t * c;
				for (int k = 0; k < 3; k++) {
					double akp = a[k][p], akq = a[k][q];
					a[k][p] = c * akp - sn * akq;
					a[k][q] = sn * akp + c * akq;
				}
				for (int k = 0; k < 3; k++) {
					double apk = a[p][k], aqk = a[q][k];
					a[p][k] = c * apk - sn * aqk;
					a[q][k] = sn * apk + c * aqk;
				}
				for (int k = 0; k < 3 && v; k++) {
					double vkp = v[k][p], vkq = v[k][q];
					v[k][p] = c * vkp - sn * vkq;
					v[k][q] = sn * vkp + c * vkq;
				}
			}
		}
	}
	for (int i = 0; i < 3; i++)
		l[i] = a[i][i];
}
