/*
 * The deployment files in firmware/deploy are real: the example robot configuration
 * loads and validates with the controller's own parser, and the systemd unit and udev
 * rule say what the README promises (unprivileged user, dialout, SIGTERM, stable name).
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include <cmocka.h>

#include "core/nbv_err.h"
#include "firmware/config.h"

static struct nbv_config cfg;
static char text[16384];

static const char *slurp(const char *path)
{
	FILE *f = fopen(path, "r");
	assert_non_null(f);
	size_t n = fread(text, 1, sizeof(text) - 1, f);
	fclose(f);
	text[n] = '\0';
	return text;
}

static void test_robot_conf_loads(void **state)
{
	(void)state;
	char err[512] = "";
	assert_int_equal(cfg_defaults(&cfg), NBV_OK);
	int rc = cfg_load_file(&cfg, "firmware/deploy/robot.conf", err, sizeof(err));
	if (rc != NBV_OK)
		fprintf(stderr, "%s\n", err);
	assert_int_equal(rc, NBV_OK);
	assert_int_equal(cfg_validate(&cfg, err, sizeof(err)), NBV_OK);
	assert_string_equal(cfg.lms, "/dev/sick-lms");
	assert_int_equal(cfg.lms_baud, 500000);
	assert_string_equal(cfg.can, "socketcan:can0");
	assert_int_equal(cfg.can_left_node, 1);
	assert_int_equal(cfg.can_right_node, 2);
	assert_string_equal(cfg.out, "/var/lib/nbvmap/run");
	/* real time on the robot: the cycle thread above the reader, both SCHED_FIFO */
	assert_int_equal(cfg.rt_cycle_prio, 80);
	assert_int_equal(cfg.rt_reader_prio, 70);
}

static void test_service_is_unprivileged(void **state)
{
	(void)state;
	const char *s = slurp("firmware/deploy/nbvmap.service");
	assert_non_null(strstr(s, "\nUser=nbvmap\n"));
	assert_non_null(strstr(s, "\nSupplementaryGroups=dialout\n"));
	assert_non_null(strstr(s, "explore --config /etc/nbvmap/robot.conf"));
	assert_non_null(strstr(s, "\nKillSignal=SIGTERM\n"));
	/* an operator stop (exit 5) is clean, a safety abort (exit 4) is not */
	assert_non_null(strstr(s, "\nSuccessExitStatus=5\n"));
	assert_non_null(strstr(s, "\nRestart=no\n"));
	/* no IP sockets: the controller listens on no network port */
	assert_non_null(strstr(s, "\nRestrictAddressFamilies=AF_CAN AF_UNIX AF_NETLINK\n"));
	assert_null(strstr(s, "AF_INET"));
	assert_non_null(strstr(s, "ip link set can0 type can bitrate 500000"));
	/* the limits that let the program raise its safety threads and lock its memory,
	 * above the priorities robot.conf asks for */
	assert_non_null(strstr(s, "\nLimitRTPRIO=90\n"));
	assert_non_null(strstr(s, "\nLimitMEMLOCK=infinity\n"));
	assert_non_null(strstr(s, "\nCPUSchedulingPolicy=other\n"));
	assert_non_null(strstr(s, "\nRestrictRealtime=no\n"));
}

static void test_udev_rule(void **state)
{
	(void)state;
	const char *s = slurp("firmware/deploy/99-sick-lms.rules");
	assert_non_null(strstr(s, "SUBSYSTEM==\"tty\""));
	assert_non_null(strstr(s, "SYMLINK+=\"sick-lms\""));
	assert_non_null(strstr(s, "GROUP=\"dialout\""));
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_robot_conf_loads),
		cmocka_unit_test(test_service_is_unprivileged),
		cmocka_unit_test(test_udev_rule),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
