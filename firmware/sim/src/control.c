/* control.c: the scenario socket (see control.h). */
#define _GNU_SOURCE
#include "control.h"

#include <errno.h>
#include <fcntl.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

int control_open(control_t *ctl, const char *path)
{
	memset(ctl, 0, sizeof(*ctl));
	for (int i = 0; i < CONTROL_MAX_CLIENTS; i++)
		ctl->c[i].fd = -1;
	ctl->listen_fd = -1;
	struct sockaddr_un a = {.sun_family = AF_UNIX};
	if (strlen(path) >= sizeof(a.sun_path)) {
		errno = ENAMETOOLONG;
		return -1;
	}
	strcpy(a.sun_path, path);
	strcpy(ctl->path, path);
	unlink(path);
	int fd = socket(AF_UNIX, SOCK_STREAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
	if (fd < 0)
		return -1;
	if (bind(fd, (struct sockaddr *)&a, sizeof(a)) < 0 || listen(fd, 4) < 0) {
		close(fd);
		return -1;
	}
	ctl->listen_fd = fd;
	return 0;
}

static void drop_client(control_client_t *c)
{
	close(c->fd);
	c->fd = -1;
	c->in_len = c->out_len = 0;
	c->truth = 0;
}

static void flush_client(control_client_t *c)
{
	size_t done = 0;
	while (done < c->out_len) {
		ssize_t n = send(c->fd, c->out + done, c->out_len - done, MSG_NOSIGNAL | MSG_DONTWAIT);
		if (n < 0) {
			if (errno != EAGAIN && errno != EINTR) {
				drop_client(c);
				return;
			}
			break;
		}
		done += (size_t)n;
	}
	memmove(c->out, c->out + done, c->out_len - done);
	c->out_len -= done;
}

void control_poll(control_t *ctl, control_handler_t handler, void *ctx)
{
	if (ctl->listen_fd < 0)
		return;
	for (;;) {
		int fd = accept4(ctl->listen_fd, NULL, NULL, SOCK_NONBLOCK | SOCK_CLOEXEC);
		if (fd < 0)
			break;
		int slot = -1;
		for (int i = 0; i < CONTROL_MAX_CLIENTS; i++)
			if (ctl->c[i].fd < 0) {
				slot = i;
				break;
			}
		if (slot < 0) {
			close(fd);
			continue;
		}
		memset(&ctl->c[slot], 0, sizeof(ctl->c[slot]));
		ctl->c[slot].fd = fd;
	}
	for (int i = 0; i < CONTROL_MAX_CLIENTS; i++) {
		control_client_t *c = &ctl->c[i];
		if (c->fd < 0)
			continue;
		for (;;) {
			char buf[512];
			ssize_t n = recv(c->fd, buf, sizeof(buf), MSG_DONTWAIT);
			if (n == 0 || (n < 0 && errno != EAGAIN && errno != EINTR)) {
				drop_client(c);
				break;
			}
			if (n < 0)
				break;
			for (ssize_t k = 0; k < n; k++) {
				char ch = buf[k];
				if (ch == '\n') {
					c->in[c->in_len] = 0;
					if (c->in_len && c->in[c->in_len - 1] == '\r')
						c->in[c->in_len - 1] = 0;
					c->in_len = 0;
					handler(ctx, i, c->in);
					if (c->fd < 0)
						break;
				} else if (c->in_len < CONTROL_LINE_BYTES - 1) {
					c->in[c->in_len++] = ch;
				}
			}
			if (c->fd < 0)
				break;
		}
		if (c->fd >= 0 && c->out_len)
			flush_client(c);
	}
}

static void queue(control_client_t *c, const char *line, size_t limit)
{
	size_t n = strlen(line);
	if (c->out_len + n + 1 > limit) {
		c->dropped++;
		return;
	}
	memcpy(c->out + c->out_len, line, n);
	c->out[c->out_len + n] = '\n';
	c->out_len += n + 1;
}

void control_send(control_t *ctl, int id, const char *line)
{
	if (id < 0 || id >= CONTROL_MAX_CLIENTS || ctl->c[id].fd < 0)
		return;
	queue(&ctl->c[id], line, CONTROL_OUT_BYTES);
}

void control_stream(control_t *ctl, const char *line)
{
	for (int i = 0; i < CONTROL_MAX_CLIENTS; i++)
		if (ctl->c[i].fd >= 0 && ctl->c[i].truth)
			queue(&ctl->c[i], line, CONTROL_OUT_BYTES / 2);
}

int control_streaming(const control_t *ctl)
{
	int n = 0;
	for (int i = 0; i < CONTROL_MAX_CLIENTS; i++)
		n += ctl->c[i].fd >= 0 && ctl->c[i].truth;
	return n;
}

void control_close(control_t *ctl)
{
	for (int i = 0; i < CONTROL_MAX_CLIENTS; i++)
		if (ctl->c[i].fd >= 0)
			drop_client(&ctl->c[i]);
	if (ctl->listen_fd >= 0) {
		close(ctl->listen_fd);
		unlink(ctl->path);
	}
	ctl->listen_fd = -1;
}
