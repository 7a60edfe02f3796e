/*
 * hostload_proxy.h - what the shim (hostload_shim.c) calls of the proxy client
 * (hostload_proxy.c).  Only self-contained FMUs have a proxy; in a lean FMU both calls are
 * constants.
 */
#ifndef GSFMU_HOSTLOAD_PROXY_H
#define GSFMU_HOSTLOAD_PROXY_H

#ifdef GSFMU_BUNDLED_RUNTIME
/* In an initialized Python host: 1 if the FMU must run in server processes (the host's
 * Python lacks numpy, its numpy is older than GSFMU_NUMPY_MIN or its CPython is older than
 * 3.10); root is the unpacked FMU.  Runs under the host's GIL and leaves its sys.modules as
 * it was. */
int gsfmu_proxy_wanted(const char *root);
/* The client function standing in for the fmi2 function `name` (NULL if there is none). */
void *gsfmu_proxy_symbol(const char *name);
#else
#define gsfmu_proxy_wanted(root) 0
#define gsfmu_proxy_symbol(name) NULL
#endif

#endif
