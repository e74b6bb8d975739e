#include "drivers/rosmsg.h"

#include <math.h>
#include <string.h>

struct rostime rostime_of(double t_s)
{
	struct rostime t = {0, 0};
	if (!(t_s >= 0.0) || t_s >= 4294967295.0)
		return t;
	double sec = floor(t_s);
	double ns = round((t_s - sec) * 1e9);
	if (ns >= 1e9) {
		sec += 1.0;
		ns -= 1e9;
	}
	t.sec = (uint32_t)sec;
	t.nsec = (uint32_t)ns;
	return t;
}

double rostime_s(struct rostime t)
{
	return (double)t.sec + 1e-9 * (double)t.nsec;
}

uint64_t rostime_u64(struct rostime t)
{
	return (uint64_t)t.sec | ((uint64_t)t.nsec << 32);
}

void ros_bytes(struct rosser *s, const void *data, size_t len)
{
	if (s->full || len > s->cap - s->len) {
		s->full = true;
		return;
	}
	if (len)
		memcpy(s->p + s->len, data, len);
	s->len += len;
}

void ros_u8(struct rosser *s, uint8_t v)
{
	ros_bytes(s, &v, 1);
}

void ros_u32(struct rosser *s, uint32_t v)
{
	uint8_t b[4] = {(uint8_t)v, (uint8_t)(v >> 8), (uint8_t)(v >> 16), (uint8_t)(v >> 24)};
	ros_bytes(s, b, 4);
}

void ros_i32(struct rosser *s, int32_t v)
{
	ros_u32(s, (uint32_t)v);
}

void ros_f32(struct rosser *s, float v)
{
	uint32_t u;
	memcpy(&u, &v, 4);
	ros_u32(s, u);
}

void ros_f64(struct rosser *s, double v)
{
	uint64_t u;
	memcpy(&u, &v, 8);
	ros_u32(s, (uint32_t)u);
	ros_u32(s, (uint32_t)(u >> 32));
}

void ros_time(struct rosser *s, struct rostime t)
{
	ros_u32(s, t.sec);
	ros_u32(s, t.nsec);
}

void ros_str(struct rosser *s, const char *text)
{
	size_t n = strlen(text);
	ros_u32(s, (uint32_t)n);
	ros_bytes(s, text, n);
}

void ros_header(struct rosser *s, uint32_t seq, struct rostime stamp, const char *frame)
{
	ros_u32(s, seq);
	ros_time(s, stamp);
	ros_str(s, frame);
}

void ros_pose2(struct rosser *s, struct pose2 p)
{
	ros_f64(s, p.x);
	ros_f64(s, p.y);
	ros_f64(s, 0.0);
	ros_f64(s, 0.0); /* quaternion x, y, z, w */
	ros_f64(s, 0.0);
	ros_f64(s, sin(0.5 * p.theta));
	ros_f64(s, cos(0.5 * p.theta));
}

static const uint8_t *take(struct rosdes *d, size_t n)
{
	if (d->bad || n > d->len - d->pos) {
		d->bad = true;
		return NULL;
	}
	const uint8_t *p = d->p + d->pos;
	d->pos += n;
	return p;
}

uint8_t rosd_u8(struct rosdes *d)
{
	const uint8_t *p = take(d, 1);
	return p ? p[0] : 0;
}

uint32_t rosd_u32(struct rosdes *d)
{
	const uint8_t *p = take(d, 4);
	return p ? (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 |
			       (uint32_t)p[3] << 24
		 : 0;
}

float rosd_f32(struct rosdes *d)
{
	uint32_t u = rosd_u32(d);
	float f;
	memcpy(&f, &u, 4);
	return f;
}

double rosd_f64(struct rosdes *d)
{
	uint64_t lo = rosd_u32(d), hi = rosd_u32(d);
	uint64_t u = lo | hi << 32;
	double v;
	memcpy(&v, &u, 8);
	return v;
}

struct rostime rosd_time(struct rosdes *d)
{
	struct rostime t;
	t.sec = rosd_u32(d);
	t.nsec = rosd_u32(d);
	return t;
}

void rosd_skip(struct rosdes *d, size_t n)
{
	(void)take(d, n);
}

void rosd_str(struct rosdes *d, char *out, size_t cap)
{
	uint32_t n = rosd_u32(d);
	const uint8_t *p = take(d, n);
	if (!out || cap == 0)
		return;
	size_t k = p ? (n < cap - 1 ? n : cap - 1) : 0;
	if (k)
		memcpy(out, p, k);
	out[k] = '\0';
}

struct rostime rosd_header(struct rosdes *d, char *frame, size_t cap)
{
	(void)rosd_u32(d); /* seq */
	struct rostime t = rosd_time(d);
	rosd_str(d, frame, cap);
	return t;
}

struct pose2 rosd_pose2(struct rosdes *d)
{
	struct pose2 p;
	p.x = rosd_f64(d);
	p.y = rosd_f64(d);
	(void)rosd_f64(d);
	double qx = rosd_f64(d), qy = rosd_f64(d), qz = rosd_f64(d), qw = rosd_f64(d);
	p.theta = atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz));
	return p;
}
