// SPDX-License-Identifier: GPL-3.0-or-later
// Shared by both MeshLab interfaces: the generated filter table, parameter text, and the round
// trip current layer -> PLY -> `python -m symfilter.plugin.hosts.bridge` -> PLY layers -> document.
#pragma once

#include <QString>
#include <QStringList>
#include <QVector>
#include <QMap>

class MeshDocument;
class MeshModel;
class Value;

struct SfParam {
    const char* name;
    const char* type;  // bool int float length choice (symfilter's catalogue types)
    const char* default_text;
    bool has_range;
    double min, max;
    const char* choices;  // newline-separated, for "choice"
    const char* unit;
    const char* doc;
};

struct SfFilter {
    const char* name;  // kebab-case, as the bridge and `symfilter describe` take it
    const char* python_name;
    const char* label;
    const char* category;
    int meshlab_class;
    const char* info;
    const SfParam* params;
    int param_count;
};

namespace symfilter {

const SfFilter* filters();
int filterCount();
QStringList choices(const SfParam& p);

// The text symfilter parses for a parameter, whatever Value type MeshLab holds (a script may give
// a RichFloat for a length declared as RichString, a RichEnum index, ...).
QString paramText(const SfParam& p, const Value& value);

// The Python that runs the bridge: $SYMFILTER_PYTHON, else the one fixed at build time.
QString python();

struct Outcome {
    bool ok = false;
    QString error;     // one line, for MeshLab's error message
    QStringList log;   // lines for MeshLab's log
};

// Run filter `f` on the current mesh of `md` with `args` (name -> text); add the result layers.
Outcome run(const SfFilter& f, const QMap<QString, QString>& args, MeshDocument& md);

}  // namespace symfilter
