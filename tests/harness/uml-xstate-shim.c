// SPDX-License-Identifier: Apache-2.0
/* LD_PRELOAD shim for Debian 12's user-mode-linux (6.1) on hosts whose XSAVE area is larger than
 * the 832 bytes (x87, SSE, AVX) that this UML saves per thread, e.g. any AVX-512 CPU.
 *
 * UML swaps a guest thread's FPU state with PTRACE_GETREGSET/SETREGSET(NT_X86_XSTATE) and a
 * fixed 832-byte buffer. Newer host kernels accept SETREGSET only with the whole XSAVE area and
 * answer EFAULT otherwise, and UML panics at its first context switch ("userspace - ptrace set fp
 * regs failed, errno = 14"). The shim keeps the whole area per (traced pid, UML's buffer): GET
 * reads the whole area and hands UML its prefix; SET writes UML's prefix over the whole area it
 * kept (or over the thread's current one) and passes the whole area on. A guest thread therefore
 * keeps its AVX-512 state across context switches, exactly as on a host with a small XSAVE area.
 * Any other request goes straight to libc. */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <elf.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>
#include <sys/ptrace.h>
#include <sys/types.h>
#include <sys/uio.h>

enum { kMaxArea = 32768, kSlots = 512 };

struct slot {
  pid_t pid;
  const void *owner;
  size_t size;
  unsigned char area[kMaxArea] __attribute__((aligned(64)));
};

static struct slot slots[kSlots];
static unsigned next_victim;

typedef long (*ptrace_fn)(int, pid_t, void *, void *);

static ptrace_fn real_ptrace(void) {
  static ptrace_fn fn;
  if (!fn) fn = (ptrace_fn)dlsym(RTLD_NEXT, "ptrace");
  return fn;
}

static struct slot *find(pid_t pid, const void *owner, int create) {
  for (unsigned i = 0; i < kSlots; ++i)
    if (slots[i].owner == owner && slots[i].pid == pid) return &slots[i];
  if (!create) return NULL;
  for (unsigned i = 0; i < kSlots; ++i)
    if (!slots[i].owner) return &slots[i];
  struct slot *s = &slots[next_victim];
  next_victim = (next_victim + 1) % kSlots;
  return s;
}

/* Reads the whole XSAVE area of pid into s; returns the real call's result. */
static long read_area(pid_t pid, struct slot *s) {
  struct iovec whole = {s->area, sizeof s->area};
  long r = real_ptrace()(PTRACE_GETREGSET, pid, (void *)(uintptr_t)NT_X86_XSTATE, &whole);
  if (r == 0) s->size = whole.iov_len;
  return r;
}

long ptrace(enum __ptrace_request request, ...) {
  va_list ap;
  va_start(ap, request);
  pid_t pid = va_arg(ap, pid_t);
  void *addr = va_arg(ap, void *);
  void *data = va_arg(ap, void *);
  va_end(ap);

  int xstate = (request == PTRACE_GETREGSET || request == PTRACE_SETREGSET) &&
               (uintptr_t)addr == NT_X86_XSTATE && data != NULL;
  if (!xstate) return real_ptrace()(request, pid, addr, data);

  struct iovec *uml = data;
  if (request == PTRACE_GETREGSET) {
    struct slot *s = find(pid, uml->iov_base, 1);
    s->pid = pid;
    s->owner = uml->iov_base;
    long r = read_area(pid, s);
    if (r != 0) {
      s->owner = NULL;
      return r;
    }
    size_t n = uml->iov_len < s->size ? uml->iov_len : s->size;
    memcpy(uml->iov_base, s->area, n);
    uml->iov_len = n;
    return 0;
  }

  struct slot *s = find(pid, uml->iov_base, 0);
  static struct slot scratch;
  if (!s) {
    s = &scratch;
    long r = read_area(pid, s);
    if (r != 0) return r;
  }
  if (uml->iov_len >= s->size) return real_ptrace()(request, pid, addr, data);
  memcpy(s->area, uml->iov_base, uml->iov_len);
  struct iovec whole = {s->area, s->size};
  return real_ptrace()(PTRACE_SETREGSET, pid, addr, &whole);
}
