// SPDX-License-Identifier: GPL-3.0-or-later
// The parameter dialog of one of our filters and its values, for both MeshLab interfaces: each glue file includes
// this after its own MeshLab headers, so RichBool & co. are that version's, and Real is its scalar
// (float in MeshLab 2020.09, double in 2025.07).
#pragma once

#include "symfilter_common.h"

#include <cstring>

namespace symfilter {

inline float parsedReal(const QString& text, float) { return text.toFloat(); }
inline double parsedReal(const QString& text, double) { return text.toDouble(); }

template <typename Real, typename List>
void addParams(List& list, const SfFilter& f)
{
    for (int i = 0; i < f.param_count; ++i) {
        const SfParam& p = f.params[i];
        QString name = p.name, text = p.default_text, doc = p.doc;
        QString label = *p.unit ? QString("%1 [%2]").arg(name, p.unit) : name;
        if (!std::strcmp(p.type, "bool")) list.addParam(RichBool(name, text == "true", label, doc));
        else if (!std::strcmp(p.type, "int")) list.addParam(RichInt(name, text.toInt(), label, doc));
        else if (!std::strcmp(p.type, "float") && p.has_range)
            list.addParam(RichDynamicFloat(name, parsedReal(text, Real()), Real(p.min), Real(p.max), label, doc));
        else if (!std::strcmp(p.type, "float")) list.addParam(RichFloat(name, parsedReal(text, Real()), label, doc));
        else if (!std::strcmp(p.type, "choice")) list.addParam(RichEnum(name, choices(p).indexOf(text), choices(p), label, doc));
        else list.addParam(RichString(name, text, label, doc + " (a length: model units, or e.g. 2% of the bbox diagonal)"));
    }
}

// The dialog's values as the text our bridge reads, by parameter name (the inverse of addParams).
template <typename List>
QMap<QString, QString> paramArgs(const List& list, const SfFilter& f)
{
    QMap<QString, QString> args;
    for (int i = 0; i < f.param_count; ++i)
        if (list.hasParameter(f.params[i].name))
            args[f.params[i].name] = paramText(f.params[i], list.getParameterByName(f.params[i].name).value());
    return args;
}

}  // namespace symfilter
