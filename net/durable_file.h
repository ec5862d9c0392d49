#ifndef CSSLAM_NET_DURABLE_FILE_H_
#define CSSLAM_NET_DURABLE_FILE_H_

#include <string>

#include "base/status.h"

namespace csslam {

// Writes `text` to `path` so that, once it returns ok, the file survives a power cut
// whole: written to PATH.tmp, fsynced, closed, renamed over `path`, and the directory
// fsynced. On any failure PATH.tmp is removed, `path` is left as it was, and the error
// names the file and the errno.
Status WriteFileDurably(const std::string& path, const std::string& text);

// fsync of the directory holding `path` (a rename or unlink in it reaches the disk).
Status SyncParentDirectory(const std::string& path);

}  // namespace csslam

#endif  // CSSLAM_NET_DURABLE_FILE_H_
